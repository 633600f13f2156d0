//! Search patterns in the insertion plane and their analysis.
//!
//! A pattern is a path the pin's tip follows while pressed; the hole is
//! found when the path passes within the capture radius `w/2` of it, `w`
//! being the capture width (about the clearance in physics, see
//! SIMULATION.md). Both patterns keep a constant spacing `w` between
//! successive arms, so they leave no gap:
//! - `circular`: an Archimedean spiral from the mean, pitch `w`;
//! - `elliptical`: stadium loops: closed parallel curves at distances
//!   `r = (k + ½) w` around a segment on the belief's major axis, joined by
//!   radial steps of `w`, the segment's length fitted to the belief so the
//!   path grows along the density's level sets. Once a loop's sides leave
//!   the region, the two end lobes are swept one after the other in
//!   back-and-forth arcs instead of whole loops. Where the belief is nearly
//!   round the Archimedean spiral is kept instead (it beats rings there).
//!
//! The lower bound for any path on a Gaussian `N(μ, S)` is
//! `E[T] ≥ 2π √det S / (w v)`; the circular spiral's expected time is
//! `π tr S / (w v)`.

use super::region::Ellipse;
use nalgebra::{Matrix2, Vector2};
use rand::Rng;
use rand::RngExt;
use rand_distr::StandardNormal;
use serde::Serialize;

/// Which pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PatternKind {
    /// Archimedean spiral from the mean.
    Circular,
    /// Stadium spiral around a segment on the major axis.
    Elliptical,
}

/// A search path in the insertion plane, with what it was built for.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Pattern {
    /// Which pattern.
    pub kind: PatternKind,
    /// The path, densely sampled (m), in the order it is followed.
    pub waypoints: Vec<Vector2<f64>>,
    /// The spacing between arms (m).
    pub spacing: f64,
    /// Half the length of the seed segment (m); 0 for the circular spiral.
    pub half_segment: f64,
    /// The region the pattern covers.
    pub region: Ellipse,
}

/// How a pattern covers its belief.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Coverage {
    /// The expected path length until the hole is found, for a hole inside
    /// the region (m).
    pub expected_length: f64,
    /// The probability mass of the belief inside the region.
    pub covered_mass: f64,
    /// The largest distance from a point of the region to the path (m);
    /// no gap means at most `w/2`.
    pub largest_gap: f64,
    /// The path's total length (m).
    pub length: f64,
}

/// `2π √det S / w`: the least expected path length of any search of a
/// Gaussian hole position (cookie-cutter detection of width `w`, densest
/// region first). Divide by the speed for a time.
///
/// ```
/// use nalgebra::Matrix2;
/// use sigmatask::search::pattern::lower_bound_length;
/// let s = Matrix2::new(4e-6, 0.0, 0.0, 1e-6);
/// assert!((lower_bound_length(&s, 5e-4) - 2.0 * std::f64::consts::PI * 2e-6 / 5e-4).abs() < 1e-12);
/// ```
pub fn lower_bound_length(cov: &Matrix2<f64>, w: f64) -> f64 {
    std::f64::consts::TAU * cov.determinant().max(0.0).sqrt() / w
}

/// `π tr S / w`: the expected path length of a circular spiral of pitch `w`
/// from the mean of a Gaussian (continuous approximation).
///
/// ```
/// use nalgebra::Matrix2;
/// use sigmatask::search::pattern::circular_expected_length;
/// let s = Matrix2::identity() * 1e-6;
/// assert!((circular_expected_length(&s, 1e-3) - std::f64::consts::PI * 2e-3).abs() < 1e-12);
/// ```
pub fn circular_expected_length(cov: &Matrix2<f64>, w: f64) -> f64 {
    std::f64::consts::PI * cov.trace() / w
}

/// Arms are laid this much closer than the capture width, so that a path
/// sampled at `w/8` still passes within `w/2` of every point between arms.
const SPACING_MARGIN: f64 = 0.98;

/// A stadium spiral of spacing `w` around the segment of half-length
/// `half_segment` on the region's major axis, out until it covers the region.
fn stadium(region: &Ellipse, half_segment: f64, capture_width: f64) -> Vec<Vector2<f64>> {
    let h = half_segment.max(0.0);
    let w = capture_width * SPACING_MARGIN;
    // How far the region reaches from the segment.
    let reach = (0..720)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 720.0;
            let u = Vector2::new(region.major * a.cos(), region.minor * a.sin());
            let along = u.x.clamp(-h, h);
            ((u.x - along).powi(2) + u.y * u.y).sqrt()
        })
        .fold(0.0, f64::max);
    // Closed loops at r = (k + ½) w: the first lies w/2 from the segment on
    // both sides, so the segment itself needs no pass of its own; each loop
    // ends where the next begins, one radial step of w further out.
    let loops = (reach / w - 0.5).max(0.0).ceil() as usize + 1;
    let step = w / 8.0;
    let mut local = Vec::new();
    // Whole loops while their sides still cross the region (|y| = r covers
    // |y| up to r + w/2); beyond, only the caps reach into it.
    let full = |r: f64| r - w / 2.0 < region.minor || h <= 0.0;
    let mut k = 0;
    while k < loops && full(w * (k as f64 + 0.5)) {
        let r = w * (k as f64 + 0.5);
        let mut t = 0.0;
        while t < 4.0 {
            local.push(stadium_point(h, r, t));
            // Advance t so the point moves about `step`, never across a
            // section's end (a straight's long steps would skip a cap).
            let speed = match t as usize {
                0 | 2 => std::f64::consts::PI * r,
                _ => 2.0 * h,
            }
            .max(w / 8.0);
            t = (t + (step / speed).min(0.25)).min(t.floor() + 1.0);
        }
        k += 1;
    }
    if k < loops {
        // The two lobes at the ends of the major axis, one after the other:
        // arcs of the caps clipped to the region grown by w/2, traversed
        // back and forth. Going round whole loops here would pay for two
        // sides of length 2h that lie outside the region, every loop.
        let grown = Ellipse {
            major: region.major + w / 2.0,
            minor: region.minor + w / 2.0,
            centre: Vector2::zeros(),
            angle: 0.0,
        };
        for side in [1.0f64, -1.0] {
            let mut forward = true;
            for j in k..loops {
                let r = w * (j as f64 + 0.5);
                let arc = |a: f64| Vector2::new(side * (h + r * a.cos()), r * a.sin());
                // The arc's half-angle inside the grown region.
                let samples = 720;
                let reach_angle = (0..=samples)
                    .map(|i| std::f64::consts::FRAC_PI_2 * i as f64 / samples as f64)
                    .take_while(|&a| grown.contains(arc(a)))
                    .last();
                let Some(limit) = reach_angle else {
                    break;
                };
                let pieces = ((2.0 * limit * r) / step).ceil().max(1.0) as usize;
                for i in 0..=pieces {
                    let f = i as f64 / pieces as f64;
                    let a = if forward {
                        -limit + 2.0 * limit * f
                    } else {
                        limit - 2.0 * limit * f
                    };
                    local.push(arc(a));
                }
                forward = !forward;
            }
        }
    } else {
        local.push(stadium_point(h, w * (loops as f64 - 0.5), 0.0));
    }
    // Straight moves between pieces, sampled like the rest.
    let mut path: Vec<Vector2<f64>> = Vec::with_capacity(local.len());
    for p in local {
        if let Some(&last) = path.last() {
            let gap: f64 = (p - last).norm();
            let pieces = (gap / step).ceil() as usize;
            for i in 1..pieces {
                path.push(last + (p - last) * (i as f64 / pieces as f64));
            }
        }
        path.push(p);
    }
    path.into_iter().map(|u| region.to_plane(u)).collect()
}

/// An Archimedean spiral `r = w θ / 2π` from the region's centre, out
/// until it covers the region.
fn archimedean(region: &Ellipse, capture_width: f64) -> Vec<Vector2<f64>> {
    let w = capture_width * SPACING_MARGIN;
    let reach = region.major;
    let step = w / 8.0;
    let mut local = Vec::new();
    let mut angle: f64 = 0.0;
    loop {
        let r = w * angle / std::f64::consts::TAU;
        local.push(Vector2::new(r * angle.cos(), r * angle.sin()));
        if r > reach + w {
            break;
        }
        // About `step` along the path: ds² = dr² + r² dθ².
        let ds_dtheta = ((w / std::f64::consts::TAU).powi(2) + r * r).sqrt();
        angle += step / ds_dtheta;
    }
    local.into_iter().map(|u| region.to_plane(u)).collect()
}

/// A point of the stadium loop of radius `r` at parameter `t ∈ [0, 4)`:
/// right cap, top side, left cap, bottom side.
fn stadium_point(h: f64, r: f64, t: f64) -> Vector2<f64> {
    use std::f64::consts::{FRAC_PI_2, PI};
    match t {
        t if t < 1.0 => {
            let a = -FRAC_PI_2 + PI * t;
            Vector2::new(h + r * a.cos(), r * a.sin())
        }
        t if t < 2.0 => Vector2::new(h - 2.0 * h * (t - 1.0), r),
        t if t < 3.0 => {
            let a = FRAC_PI_2 + PI * (t - 2.0);
            Vector2::new(-h + r * a.cos(), r * a.sin())
        }
        t => Vector2::new(-h + 2.0 * h * (t - 3.0), -r),
    }
}

impl Pattern {
    /// The circular (Archimedean) spiral of pitch `w` from the region's centre.
    pub fn circular(region: Ellipse, w: f64) -> Pattern {
        Pattern {
            kind: PatternKind::Circular,
            waypoints: archimedean(&region, w),
            spacing: w,
            half_segment: 0.0,
            region,
        }
    }

    /// The stadium spiral with a given half-segment.
    pub fn stadium(region: Ellipse, half_segment: f64, w: f64) -> Pattern {
        Pattern {
            kind: PatternKind::Elliptical,
            waypoints: stadium(&region, half_segment, w),
            spacing: w,
            half_segment,
            region,
        }
    }

    /// The elliptical pattern fitted to the Gaussian `N(centre, cov)`: the
    /// stadium spiral over `region` whose segment length minimises the
    /// expected search length (golden-section search).
    ///
    /// ```
    /// use nalgebra::{Matrix2, Vector2};
    /// use sigmatask::search::{Ellipse, pattern::{Pattern, lower_bound_length}};
    /// let cov = Matrix2::new(16e-6, 0.0, 0.0, 1e-6); // σ1/σ2 = 4
    /// let region = Ellipse::sigma(Vector2::zeros(), &cov, 3.0);
    /// let fitted = Pattern::elliptical(region, &cov, 5e-4);
    /// let ratio = fitted.coverage(&cov).expected_length / lower_bound_length(&cov, 5e-4);
    /// assert!(ratio < 1.25, "{ratio}");
    /// ```
    pub fn elliptical(region: Ellipse, cov: &Matrix2<f64>, w: f64) -> Pattern {
        // The objective on a coarser grid (w/4): it ranks segment lengths
        // the same and costs a quarter.
        let cost = |h: f64| {
            Pattern::stadium(region, h, w)
                .coverage_on(cov, w / 4.0, w)
                .expected_length
        };
        let (mut lo, mut hi) = (0.0, region.major);
        let ratio = (5f64.sqrt() - 1.0) / 2.0;
        let (mut a, mut b) = (hi - ratio * (hi - lo), lo + ratio * (hi - lo));
        let (mut fa, mut fb) = (cost(a), cost(b));
        // 14 golden-section steps narrow the bracket to 0.1 % of the axis.
        for _ in 0..14 {
            if fa < fb {
                hi = b;
                b = a;
                fb = fa;
                a = hi - ratio * (hi - lo);
                fa = cost(a);
            } else {
                lo = a;
                a = b;
                fa = fb;
                b = lo + ratio * (hi - lo);
                fb = cost(b);
            }
        }
        let best = if fa < fb { a } else { b };
        let stadium = Pattern::stadium(region, best, w);
        // Where the belief is nearly round the Archimedean spiral does
        // better than rings: keep whichever is shorter to the hole.
        let spiral = Pattern {
            kind: PatternKind::Elliptical,
            ..Pattern::circular(region, w)
        };
        if spiral.coverage_on(cov, w / 4.0, w).expected_length
            < stadium.coverage_on(cov, w / 4.0, w).expected_length
        {
            spiral
        } else {
            stadium
        }
    }

    /// The path's length (m).
    pub fn length(&self) -> f64 {
        self.waypoints
            .windows(2)
            .map(|p| (p[1] - p[0]).norm())
            .sum()
    }

    /// The expected length until a hole distributed as `N(region centre,
    /// cov)` is found, the mass the region covers and the largest gap, on a
    /// grid of `w/8` over the region: each grid point's first-hit arc length
    /// (the first path point within `w/2`), weighted by the density.
    pub fn coverage(&self, cov: &Matrix2<f64>) -> Coverage {
        self.coverage_on(cov, self.spacing / 8.0, self.spacing)
    }

    /// [`coverage`](Self::coverage) for a search that finds the hole within
    /// `capture / 2` of the path, whatever the pattern's spacing (a cell
    /// whose compliance pulls the hole in from farther than half the
    /// spacing).
    ///
    /// ```
    /// use nalgebra::{Matrix2, Vector2};
    /// use sigmatask::search::{Ellipse, Pattern};
    /// let cov = Matrix2::identity() * 1e-6;
    /// let spiral = Pattern::circular(Ellipse::sigma(Vector2::zeros(), &cov, 3.0), 5e-4);
    /// let wide = spiral.coverage_with_capture(&cov, 8e-4).expected_length;
    /// assert!(wide < spiral.coverage(&cov).expected_length);
    /// ```
    pub fn coverage_with_capture(&self, cov: &Matrix2<f64>, capture: f64) -> Coverage {
        self.coverage_on(cov, self.spacing.min(capture) / 8.0, capture)
    }

    /// [`coverage`](Self::coverage) on a grid of the given cell size, with
    /// the hole found within `w / 2` of the path.
    fn coverage_on(&self, cov: &Matrix2<f64>, cell: f64, w: f64) -> Coverage {
        let region = &self.region;
        let (nx, ny) = (
            (2.0 * region.major / cell).ceil() as usize + 1,
            (2.0 * region.minor / cell).ceil() as usize + 1,
        );
        let inverse = cov.try_inverse().unwrap_or_else(Matrix2::zeros);
        let density = |p: Vector2<f64>| {
            let d = p - region.centre;
            (-0.5 * (d.transpose() * inverse * d)[0]).exp()
        };
        // Grid in the region's own axes.
        let point = |i: usize, j: usize| {
            region.to_plane(Vector2::new(
                -region.major + i as f64 * cell,
                -region.minor + j as f64 * cell,
            ))
        };
        let mut first_hit = vec![f64::INFINITY; nx * ny];
        let mut nearest = vec![f64::INFINITY; nx * ny];
        let reach = (w / cell).ceil() as i64 + 1;
        let mut s = 0.0;
        for (index, p) in self.waypoints.iter().enumerate() {
            if index > 0 {
                s += (p - self.waypoints[index - 1]).norm();
            }
            let u = region.to_local(*p);
            let ci = ((u.x + region.major) / cell).round() as i64;
            let cj = ((u.y + region.minor) / cell).round() as i64;
            for di in -reach..=reach {
                for dj in -reach..=reach {
                    let (i, j) = (ci + di, cj + dj);
                    if i < 0 || j < 0 || i >= nx as i64 || j >= ny as i64 {
                        continue;
                    }
                    let k = i as usize * ny + j as usize;
                    let d = (point(i as usize, j as usize) - p).norm();
                    nearest[k] = nearest[k].min(d);
                    if d <= w / 2.0 && first_hit[k].is_infinite() {
                        first_hit[k] = s;
                    }
                }
            }
        }
        let (mut weighted, mut mass, mut total, mut gap) = (0.0, 0.0, 0.0, 0.0f64);
        for i in 0..nx {
            for j in 0..ny {
                let p = point(i, j);
                if !region.contains(p) {
                    continue;
                }
                let k = i * ny + j;
                let f = density(p);
                total += f;
                gap = gap.max(nearest[k]);
                if first_hit[k].is_finite() {
                    weighted += f * first_hit[k];
                    mass += f;
                }
            }
        }
        // The region's mass under the Gaussian, from the Mahalanobis radius
        // of its boundary (exact when the region is the Gaussian's level set).
        let boundary = region.to_plane(Vector2::new(0.0, region.minor)) - region.centre;
        let k2 = (boundary.transpose() * inverse * boundary)[0];
        Coverage {
            expected_length: if mass > 0.0 {
                weighted / mass
            } else {
                f64::INFINITY
            },
            covered_mass: if total > 0.0 {
                (1.0 - (-0.5 * k2).exp()) * mass / total
            } else {
                0.0
            },
            largest_gap: gap,
            length: self.length(),
        }
    }

    /// The same expectation by Monte Carlo: `n` holes drawn from
    /// `N(region centre, cov)`, kept when inside the region, each searched
    /// along the path. For validating [`coverage`](Self::coverage).
    pub fn monte_carlo_length<R: Rng + ?Sized>(
        &self,
        cov: &Matrix2<f64>,
        n: usize,
        rng: &mut R,
    ) -> f64 {
        let l = cov.cholesky().map(|c| c.l()).unwrap_or_else(Matrix2::zeros);
        let mut cumulative = vec![0.0; self.waypoints.len()];
        for i in 1..self.waypoints.len() {
            cumulative[i] = cumulative[i - 1] + (self.waypoints[i] - self.waypoints[i - 1]).norm();
        }
        let (mut total, mut count) = (0.0, 0usize);
        let capture = self.spacing / 2.0;
        for _ in 0..n {
            let z = Vector2::new(rng.sample(StandardNormal), rng.sample(StandardNormal));
            let hole = self.region.centre + l * z;
            if !self.region.contains(hole) {
                continue;
            }
            if let Some(i) = self
                .waypoints
                .iter()
                .position(|p| (p - hole).norm() <= capture)
            {
                total += cumulative[i];
                count += 1;
            }
        }
        if count == 0 {
            f64::INFINITY
        } else {
            total / count as f64
        }
    }
}
