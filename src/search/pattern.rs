//! Search patterns in the insertion plane and their analysis.
//!
//! A pattern is a path the pin's tip follows while pressed; the hole is
//! found when the path passes within the capture radius `w/2` of it, `w`
//! being the capture width (about the clearance in physics, see
//! SIMULATION.md). Both patterns keep a constant spacing `w` between
//! successive arms, so they leave no gap:
//! - `circular`: an Archimedean spiral from the mean, pitch `w`;
//! - `elliptical`: a stadium spiral: a pass along a segment on the
//!   belief's major axis, then turns `w` apart around it (parallel curves
//!   of the segment), the segment's length fitted to the belief so the path
//!   grows along the density's level sets. Once the turns' sides leave the
//!   region, the two end lobes are swept in back-and-forth arcs, a few
//!   arcs of one before crossing to the other (also fitted). Where the
//!   belief is nearly round the Archimedean spiral is kept instead.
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
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, schemars::JsonSchema,
)]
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
    /// Arcs of one end lobe swept before crossing to the other, once the
    /// stadium's sides leave the region; `None` for one lobe after the
    /// other (and for the circular spiral, which has no lobes).
    pub lobe_turns: Option<usize>,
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

/// Arms are laid this much closer than the capture width, a margin for
/// rounding: coverage is judged on the polyline, so arms exactly `w` apart
/// would leave the points midway at exactly `w/2`.
const SPACING_MARGIN: f64 = 0.995;

/// The lobe sweeps the fit chooses among: two, four or eight arcs of one
/// end lobe before crossing to the other, or one lobe after the other.
/// (Alternating every arc loses 1–15 % at σ1/σ2 = 4–12: each crossing is
/// a segment's length.)
const LOBE_TURNS: [Option<usize>; 4] = [Some(2), Some(4), Some(8), None];

/// A stadium spiral of spacing `w` around the segment of half-length
/// `half_segment` on the region's major axis, out until it covers the region.
///
/// The arm's distance from the segment grows by `w` a turn, all of it
/// round the left cap: turn n runs the right cap and the top side at
/// `r = w n`, the left cap out from `w n` to `w (n + 1)`, the bottom side
/// at `w (n + 1)`. Every arm lies exactly `w` outside the one a turn
/// earlier, and the sides lie `w` apart across the segment too: the path
/// starts with a pass along the segment itself (r = 0, the densest line
/// first) and its first bottom side is `w` below it. (Growing a quarter of
/// `w` in each section instead lays the first turn's sides `¾ w` apart
/// across the segment, a band of `w/4` the length of the segment covered
/// twice before most holes are reached; closed loops from `r = w/2` pay a
/// radial step each turn.)
///
/// Once the sides of a turn no longer cross the region, only the lobes at
/// the two ends are left: their arcs, clipped to the region grown by `w/2`,
/// are swept back and forth, `lobe_turns` arcs of one lobe before crossing
/// to the other (`None`: one lobe after the other).
fn stadium(
    region: &Ellipse,
    half_segment: f64,
    capture_width: f64,
    lobe_turns: Option<usize>,
) -> Vec<Vector2<f64>> {
    use std::f64::consts::PI;
    let h = half_segment.max(0.0);
    let w = capture_width * SPACING_MARGIN;
    let step = w / 8.0;
    // How far the region reaches from the segment.
    let reach = (0..720)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 720.0;
            let u = Vector2::new(region.major * a.cos(), region.minor * a.sin());
            let along = u.x.clamp(-h, h);
            ((u.x - along).powi(2) + u.y * u.y).sqrt()
        })
        .fold(0.0, f64::max);
    // Turn n's arm is at r = w n on the right cap and the top side, grows
    // to w (n + 1) round the left cap and stays there along the bottom; the
    // last turn needed is the first whose smallest radius is within w/2 of
    // the reach.
    let turns = ((reach - w / 2.0) / w).max(0.0).ceil() as usize + 1;
    let radius = |tau: f64| {
        let n = tau.floor();
        w * (n + (4.0 * (tau - n) - 2.0).clamp(0.0, 1.0))
    };
    let mut local = Vec::new();
    // Whole turns while their sides cross the region: turn n's top side
    // lies at r = w n and covers down to w n − w/2.
    let mut n = 0;
    while n < turns && (h <= 0.0 || w * n as f64 - w / 2.0 < region.minor) {
        let mut tau = if n == 0 { 0.25 } else { n as f64 };
        let end = (n + 1) as f64;
        local.push(stadium_point(h, radius(tau), 4.0 * (tau - n as f64)));
        while tau < end {
            let t = 4.0 * (tau - n as f64);
            let section = t.floor();
            // A section's length per unit τ is four times its own length;
            // the left cap (section 2) also grows by w.
            let length = match section as usize {
                0 => PI * radius(tau),
                2 => (PI * radius(tau)).hypot(w),
                _ => 2.0 * h,
            };
            let d_tau = step / (4.0 * length.max(w / 8.0));
            // Never across a section's end (a straight's long steps would
            // skip a cap).
            tau = (tau + d_tau).min(n as f64 + (section + 1.0) / 4.0);
            let t = (4.0 * (tau - n as f64)).min(4.0);
            local.push(stadium_point(h, radius(tau), t));
        }
        n += 1;
    }
    if n < turns {
        let grown = Ellipse {
            major: region.major + w / 2.0,
            minor: region.minor + w / 2.0,
            centre: Vector2::zeros(),
            angle: 0.0,
        };
        // Turn j's arc on one lobe, the same radius at each angle as the
        // spiral would have had, only the part in the grown region.
        let arc = |right: bool, j: usize| -> Vec<Vector2<f64>> {
            let (centre, start, base) = if right {
                (h, -PI / 2.0, j as f64)
            } else {
                (-h, PI / 2.0, j as f64 + 0.5)
            };
            let outer = radius(base + 0.25);
            let pieces = (PI * outer / step).ceil().max(1.0) as usize;
            (0..=pieces)
                .map(|i| {
                    let f = i as f64 / pieces as f64;
                    let (r, a) = (radius(base + f / 4.0), start + PI * f);
                    Vector2::new(centre + r * a.cos(), r * a.sin())
                })
                .filter(|p| grown.contains(*p))
                .collect()
        };
        // A bigger arc about the same centre is outside the convex region
        // wherever a smaller one is, so each lobe ends at its first empty arc.
        let lobe = |right: bool| -> Vec<Vec<Vector2<f64>>> {
            (n..turns)
                .map(|j| arc(right, j))
                .take_while(|a| !a.is_empty())
                .collect()
        };
        let lobes = [lobe(true), lobe(false)];
        let mut next = [0usize; 2];
        let mut side = 0;
        let per_visit = lobe_turns.unwrap_or(usize::MAX).max(1);
        while next[0] < lobes[0].len() || next[1] < lobes[1].len() {
            let mut taken = 0;
            while taken < per_visit && next[side] < lobes[side].len() {
                let mut arc = lobes[side][next[side]].clone();
                // Start each arc at the end nearer to where the path is.
                if let (Some(here), Some(first), Some(last)) =
                    (local.last(), arc.first(), arc.last())
                    && (last - here).norm() < (first - here).norm()
                {
                    arc.reverse();
                }
                local.extend(arc);
                next[side] += 1;
                taken += 1;
            }
            side = 1 - side;
        }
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

/// Along the polyline through `waypoints`: the first arc length at which
/// it comes within `√capture2` of `q` (if it does), and its nearest
/// distance to `q` (up to the hit only, when `stop_at_hit`).
fn polyline_hit(
    waypoints: &[Vector2<f64>],
    q: Vector2<f64>,
    capture2: f64,
    stop_at_hit: bool,
) -> (Option<f64>, f64) {
    let (mut s, mut hit, mut nearest2) = (0.0, None, f64::INFINITY);
    let single = (waypoints.len() == 1).then(|| [waypoints[0], waypoints[0]]);
    let pairs = waypoints.windows(2).map(|p| [p[0], p[1]]).chain(single);
    for [a, b] in pairs {
        let length = (b - a).norm();
        let d = q - a;
        let t = if length > 0.0 {
            d.dot(&(b - a)) / length
        } else {
            0.0
        };
        let across2 = (d.norm_squared() - t * t).max(0.0);
        let closest = t.clamp(0.0, length);
        let d2 = across2 + (t - closest).powi(2);
        nearest2 = nearest2.min(d2);
        if hit.is_none() && d2 <= capture2 {
            hit = Some(s + (t - (capture2 - across2).sqrt()).max(0.0));
            if stop_at_hit {
                break;
            }
        }
        s += length;
    }
    (hit, nearest2.sqrt())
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
            lobe_turns: None,
            region,
        }
    }

    /// The stadium spiral with a given half-segment, sweeping `lobe_turns`
    /// arcs of an end lobe before crossing to the other (`None`: one lobe
    /// after the other).
    ///
    /// ```
    /// use nalgebra::{Matrix2, Vector2};
    /// use sigmatask::search::{Ellipse, Pattern};
    /// let cov = Matrix2::new(16e-6, 0.0, 0.0, 1e-6);
    /// let region = Ellipse::sigma(Vector2::zeros(), &cov, 3.0);
    /// let pattern = Pattern::stadium(region, 4e-3, Some(2), 5e-4);
    /// // It starts on the segment and leaves no gap wider than w/2.
    /// assert!((pattern.waypoints[0] - Vector2::new(4e-3, 0.0)).norm() < 1e-9);
    /// assert!(pattern.coverage(&cov).largest_gap <= 0.51 * 5e-4);
    /// ```
    pub fn stadium(
        region: Ellipse,
        half_segment: f64,
        lobe_turns: Option<usize>,
        w: f64,
    ) -> Pattern {
        Pattern {
            kind: PatternKind::Elliptical,
            waypoints: stadium(&region, half_segment, w, lobe_turns),
            spacing: w,
            half_segment,
            lobe_turns,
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
        let cost = |pattern: &Pattern| pattern.coverage_on(cov, w / 4.0, w).expected_length;
        let golden = (5f64.sqrt() - 1.0) / 2.0;
        let mut best: Option<(f64, Pattern)> = None;
        let mut keep = |pattern: Pattern| {
            let c = cost(&pattern);
            if best.as_ref().is_none_or(|(b, _)| c < *b) {
                best = Some((c, pattern));
            }
        };
        // The segment's length by golden section at four end turns a visit,
        // then the other lobe sweeps at that length (the best length hardly
        // depends on them).
        let at = |h: f64| cost(&Pattern::stadium(region, h, Some(4), w));
        let (mut lo, mut hi) = (0.0, region.major);
        let (mut a, mut b) = (hi - golden * (hi - lo), lo + golden * (hi - lo));
        let (mut fa, mut fb) = (at(a), at(b));
        // 12 golden-section steps narrow the bracket to 0.3 % of the axis.
        for _ in 0..12 {
            if fa < fb {
                hi = b;
                b = a;
                fb = fa;
                a = hi - golden * (hi - lo);
                fa = at(a);
            } else {
                lo = a;
                a = b;
                fa = fb;
                b = lo + golden * (hi - lo);
                fb = at(b);
            }
        }
        let h = if fa < fb { a } else { b };
        for lobe_turns in LOBE_TURNS {
            keep(Pattern::stadium(region, h, lobe_turns, w));
        }
        // Where the belief is nearly round the Archimedean spiral does
        // better: keep whichever is shorter to the hole.
        keep(Pattern {
            kind: PatternKind::Elliptical,
            ..Pattern::circular(region, w)
        });
        best.map(|(_, pattern)| pattern)
            .unwrap_or_else(|| Pattern::circular(region, w))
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
    /// the hole found within `w / 2` of the path. The path is the polyline
    /// through the waypoints (what the tip follows), and each grid point's
    /// first hit is exact on it: the first arc length at which the polyline
    /// comes within `w / 2`.
    fn coverage_on(&self, cov: &Matrix2<f64>, cell: f64, w: f64) -> Coverage {
        let region = &self.region;
        // At least two cells across the region's half-axes (a belief tighter
        // than the grid), but no finer than w/64.
        let cell = cell
            .min(region.minor / 2.0)
            .min(region.major / 2.0)
            .max(w / 64.0);
        let (nx, ny) = (
            (2.0 * region.major / cell).ceil() as usize + 1,
            (2.0 * region.minor / cell).ceil() as usize + 1,
        );
        // Everything in the region's own axes, where the grid is aligned.
        let local_cov = {
            let (c, s) = (region.angle.cos(), region.angle.sin());
            let r = Matrix2::new(c, s, -s, c);
            r * cov * r.transpose()
        };
        let inverse = local_cov.try_inverse().unwrap_or_else(Matrix2::zeros);
        let point = |i: usize, j: usize| {
            Vector2::new(
                -region.major + i as f64 * cell,
                -region.minor + j as f64 * cell,
            )
        };
        let centre = region.to_local(region.centre);
        let mut first_hit = vec![f64::INFINITY; nx * ny];
        let mut nearest = vec![f64::INFINITY; nx * ny];
        let capture2 = (w / 2.0).powi(2);
        // The nearest distance is tracked out to w, enough to tell a gap.
        let margin = w;
        let local: Vec<Vector2<f64>> = self.waypoints.iter().map(|p| region.to_local(*p)).collect();
        let index = |x: f64, lo: f64, n: usize| ((x - lo) / cell).clamp(0.0, (n - 1) as f64);
        let mut s0 = 0.0;
        let segments = local.windows(2).map(|p| (p[0], p[1])).chain(
            // A path of one point is a segment of length zero.
            (local.len() == 1).then(|| (local[0], local[0])),
        );
        for (a, b) in segments {
            let length = (b - a).norm();
            let along = if length > 0.0 {
                (b - a) / length
            } else {
                Vector2::x()
            };
            let (lo, hi) = (a.inf(&b), a.sup(&b));
            let i0 = index(lo.x - margin, -region.major, nx).floor() as usize;
            let i1 = index(hi.x + margin, -region.major, nx).ceil() as usize;
            let j0 = index(lo.y - margin, -region.minor, ny).floor() as usize;
            let j1 = index(hi.y + margin, -region.minor, ny).ceil() as usize;
            for i in i0..=i1 {
                for j in j0..=j1 {
                    let q = point(i, j) - a;
                    let t = q.dot(&along);
                    let across2 = (q.norm_squared() - t * t).max(0.0);
                    let k = i * ny + j;
                    let closest = t.clamp(0.0, length);
                    let d2 = across2 + (t - closest).powi(2);
                    if d2 < nearest[k] {
                        nearest[k] = d2;
                    }
                    if first_hit[k].is_infinite() && d2 <= capture2 {
                        // The first point of the segment within w/2.
                        let entry = t - (capture2 - across2).max(0.0).sqrt();
                        first_hit[k] = s0 + entry.max(0.0);
                    }
                }
            }
            s0 += length;
        }
        let inside = |u: Vector2<f64>| {
            (u.x / region.major.max(1e-300)).powi(2) + (u.y / region.minor.max(1e-300)).powi(2)
                <= 1.0 + 1e-12
        };
        let (mut weighted, mut mass, mut total, mut gap) = (0.0, 0.0, 0.0, 0.0f64);
        for i in 0..nx {
            for j in 0..ny {
                let u = point(i, j);
                if !inside(u) {
                    continue;
                }
                let k = i * ny + j;
                let d = u - centre;
                let f = (-0.5 * (d.transpose() * inverse * d)[0]).exp();
                total += f;
                gap = gap.max(nearest[k].sqrt());
                if first_hit[k].is_finite() {
                    weighted += f * first_hit[k];
                    mass += f;
                }
            }
        }
        if total == 0.0 {
            // A region smaller than a cell: its centre stands for it.
            let (hit, distance) =
                polyline_hit(&self.waypoints, region.centre, (w / 2.0).powi(2), false);
            total = 1.0;
            gap = distance;
            if let Some(s) = hit {
                weighted = s;
                mass = 1.0;
            }
        }
        // The region's mass under the Gaussian, from the Mahalanobis radius
        // of its boundary (exact when the region is the Gaussian's level set).
        let boundary = Vector2::new(0.0, region.minor) - centre;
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
    /// along the polyline of the waypoints (the first arc length within
    /// `w/2`). For validating [`coverage`](Self::coverage).
    pub fn monte_carlo_length<R: Rng + ?Sized>(
        &self,
        cov: &Matrix2<f64>,
        n: usize,
        rng: &mut R,
    ) -> f64 {
        let l = cov.cholesky().map(|c| c.l()).unwrap_or_else(Matrix2::zeros);
        let capture2 = (self.spacing / 2.0).powi(2);
        let first_hit = |hole: Vector2<f64>| polyline_hit(&self.waypoints, hole, capture2, true).0;
        let (mut total, mut count) = (0.0, 0usize);
        for _ in 0..n {
            let z = Vector2::new(rng.sample(StandardNormal), rng.sample(StandardNormal));
            let hole = self.region.centre + l * z;
            if !self.region.contains(hole) {
                continue;
            }
            if let Some(s) = first_hit(hole) {
                total += s;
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
