//! The planar grasp: two parallel jaws close on a part standing on the
//! table, push and turn it, and stop on it; the finger width they read
//! tells which way it ended up. The footprint is a box's rectangle or any
//! convex polygon (a mesh's section at the pads' height): corners, edges,
//! the yaws where an edge lies flat and the width function all come from
//! its outline.
//!
//! Everything here is in the **gripper frame** projected on the table: `x`
//! is the closing direction, the pads' faces sit at `x = ±d` and span
//! `y ∈ [−p, p]`, and a box's planar state is `(x, y, θ)` with θ the angle
//! of the box's own x axis from the gripper's.
//!
//! The motion model ([`SqueezeModel`]) is quasi-static, in two phases:
//!
//! 1. **One pad pushes** (the nearer one touches first). The box slides on
//!    the table with an ellipsoidal limit surface of radius `c`
//!    ([`friction_radius`]); the contact is a corner on the pad's face, a
//!    pad edge on a box face, or a face on the face. The contact sticks when
//!    the force that would make it stick lies in the pad's friction cone and
//!    slides along the cone's edge otherwise (Lynch & Mason), and the box
//!    moves with the resulting twist until the other pad touches (a pad
//!    edge on a face slides along it and leaves the box's place along the
//!    jaws alone: see `push`).
//! 2. **Both pads touch.** If the line between the two contacts lies inside
//!    both friction cones the grasp is in equilibrium where it is: the box
//!    **jams** at its current yaw (a corner on a pad face, as the sim cell
//!    shows beyond about 46° for a 20 × 50 mm box between 20 mm pads at
//!    μ = 0.8). Otherwise the squeeze turns it to the nearest minimum of the
//!    width function `w(θ) = 2(a|cos θ| + b|sin θ|)` (Goldberg's squeeze),
//!    centred between the pads. A corner that sits on a pad face while the
//!    other contact slides is pinned along the jaws, so the box pivots about
//!    it and shifts along the jaws by what the turn moves that corner.
//!
//! Near a pad's edge the kind of contact is decided by millimetres the
//! model does not know (edge rounding, dynamics); [`SqueezeNoise`] makes
//! the model stochastic there and adds the residual spread measured in the
//! sim cell, so that the particle filter ([`update`]) stays honest.

use crate::belief::{Particles, Update};
use nalgebra::{Isometry3, Matrix2, Translation3, UnitQuaternion, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::Serialize;

/// The radius `c = m_max / f_max` of the ellipsoidal limit surface of a
/// rectangle `2p × 2q` with uniform pressure: the mean distance of its
/// points from the centre.
///
/// ```
/// use sigmatask::estimate::grasp::friction_radius;
/// // ALGORITHMS.md §4: a 63 × 26 mm footprint gives 17.92 mm.
/// assert!((friction_radius(0.0315, 0.013) - 0.01792).abs() < 1e-5);
/// ```
pub fn friction_radius(p: f64, q: f64) -> f64 {
    let r0 = (p * p + q * q).sqrt();
    (r0 + p * p / (2.0 * q) * ((q + r0) / p).ln() + q * q / (2.0 * p) * ((p + r0) / q).ln()) / 3.0
}

/// The spread the model adds to its predictions (all σ; m and rad).
/// Defaults measured in the sim cell (20 × 50 mm box, 20 mm pads, μ = 0.8,
/// 30 N): a box squared from a small angle ends within 0.02 mm of the
/// centre and 0.02° of the pads (RMS), one turned 20–45° within 0.04 mm and
/// 0.06°; jammed boxes creep 1–3.5° while the grip builds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SqueezeNoise {
    /// Where a pad's edge effectively is (m): contacts within about this of
    /// the edge may be a corner on the face or the edge on a face.
    pub edge: f64,
    /// Residual offset across the jaws of a squared box (m)…
    pub aligned_x: f64,
    /// …and its growth per radian turned (m/rad).
    pub aligned_x_per_turn: f64,
    /// Residual yaw of a squared box (rad)…
    pub aligned_yaw: f64,
    /// …and its growth per radian turned (rad/rad).
    pub aligned_yaw_per_turn: f64,
    /// Residual shift along the jaws of a squared box (m).
    pub aligned_y: f64,
    /// The shift along the jaws' share of the pivot travel (fraction).
    pub pivot_fraction: f64,
    /// The shift along the jaws per radian turned (m/rad): the sim cell's
    /// pushed boxes end up to 0.9 mm along the jaws after a 40° turn.
    pub y_per_turn: f64,
    /// Creep of a jammed box's yaw (rad).
    pub jammed_yaw: f64,
    /// Shift of a jammed box along the jaws (m).
    pub jammed_y: f64,
}

impl Default for SqueezeNoise {
    fn default() -> Self {
        SqueezeNoise {
            edge: 1e-3,
            aligned_x: 0.02e-3,
            aligned_x_per_turn: 0.03e-3,
            aligned_yaw: 0.02f64.to_radians(),
            aligned_yaw_per_turn: 1.1e-3,
            aligned_y: 0.05e-3,
            pivot_fraction: 0.1,
            y_per_turn: 1.5e-3,
            jammed_yaw: 2f64.to_radians(),
            jammed_y: 0.5e-3,
        }
    }
}

/// How a squeeze ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SqueezeKind {
    /// Turned to a face on each pad, centred.
    Aligned,
    /// Held on a corner at the yaw where both pads touched.
    Jammed,
    /// The pads closed past the box without touching it.
    Missed,
}

/// The predicted end of one squeeze.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Squeeze {
    /// The box's final planar state `(x, y, θ)` in the gripper frame.
    pub state: Vector3<f64>,
    /// The finger width, inner face to inner face (m); 0 when missed.
    pub width: f64,
    /// How it ended.
    pub kind: SqueezeKind,
}

/// Two parallel jaws closing on a convex footprint standing on the table
/// (a box's rectangle, a mesh's section), in the gripper frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SqueezeModel {
    /// The footprint's corners, counter-clockwise, around its centre of
    /// area (m, the part's own planar frame).
    outline: Vec<Vector2<f64>>,
    /// The angles of yaw (mod π) at which one of its edges lies flat on
    /// the pads, ascending in `[0, π)`.
    flat: Vec<f64>,
    /// `(first, step)` when those angles are evenly spaced (a box every
    /// 90°, a regular hexagon every 60°).
    flat_every: Option<(f64, f64)>,
    /// The limit surface's radius `c` (m): the mean distance of the
    /// footprint's points from its centre.
    friction_radius: f64,
    /// Half the width of a pad face along the jaws (m).
    pub pad_half_width: f64,
    /// Friction between pads and box.
    pub pad_friction: f64,
    /// How far the pads sink into the box at the grip force (m): the width
    /// reads this much less than the box.
    pub penetration: f64,
    /// Spread added by [`SqueezeModel::squeeze_noisy`].
    pub noise: SqueezeNoise,
}

/// A contact between a pad and the box.
#[derive(Debug, Clone, Copy)]
struct Contact {
    /// Where (gripper frame).
    point: Vector2<f64>,
    /// The direction the pad pushes the box (unit).
    normal: Vector2<f64>,
    /// The box corner (0–3) when a corner sits on the pad's face.
    corner: Option<usize>,
    /// How far the contact is from the jaws' mid-line along the pad's
    /// outward direction (m).
    reach: f64,
}

/// Pushing resolution: pad travel per quasi-static step (m).
const PUSH_STEP: f64 = 0.2e-3;
/// A box this close to square is squared by the pads' compliance (rad).
const ALIGNED_WITHIN: f64 = 0.0175;
/// The far pad touches once the gap is below this (m): far below the
/// width reading's noise.
const CONTACT_GAP: f64 = 5e-6;
/// Contacts within this of the farthest point count as one face (m).
const FACE_TOLERANCE: f64 = 1e-7;

fn rotation(theta: f64) -> Matrix2<f64> {
    let (s, c) = theta.sin_cos();
    Matrix2::new(c, -s, s, c)
}

fn cross(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// A place a pad can touch: how far out it reaches, the point, and the
/// corner it is or the edge it lies on.
type Candidate = (f64, Vector2<f64>, Option<usize>, Option<usize>);

/// The contact of the pad on `side` with a footprint whose corners are
/// `corners` (gripper frame, counter-clockwise); `store` holds at least
/// `corners.len() + 4` candidates.
#[inline(always)]
fn contact_among(
    corners: &[Vector2<f64>],
    store: &mut [Candidate],
    side: f64,
    p: f64,
) -> Option<Contact> {
    let n = corners.len();
    // Candidates: corners inside the span, and where edges cross its
    // borders; the pad touches the one farthest out.
    let mut count = 0;
    for (i, &c) in corners.iter().enumerate() {
        if c.y.abs() <= p {
            store[count] = (side * c.x, c, Some(i), None);
            count += 1;
        }
    }
    for i in 0..n {
        let (a, b) = (corners[i], corners[if i + 1 == n { 0 } else { i + 1 }]);
        for border in [-p, p] {
            if (a.y - border) * (b.y - border) < 0.0 && count < store.len() {
                let t = (border - a.y) / (b.y - a.y);
                let point = a + (b - a) * t;
                store[count] = (side * point.x, point, None, Some(i));
                count += 1;
            }
        }
    }
    let candidates = &store[..count];
    let reach = candidates
        .iter()
        .map(|c| c.0)
        .fold(f64::NEG_INFINITY, f64::max);
    if !reach.is_finite() {
        return None;
    }
    let mut ties = candidates.iter().filter(|c| c.0 >= reach - FACE_TOLERANCE);
    let &(_, first_point, first_corner, first_edge) = ties.next()?;
    let (lo, hi) = ties.fold((first_point.y, first_point.y), |acc, c| {
        (acc.0.min(c.1.y), acc.1.max(c.1.y))
    });
    let first = Some((first_point, first_corner, first_edge));
    let (point, corner, edge) = first?;
    let push = Vector2::new(-side, 0.0);
    if hi - lo > FACE_TOLERANCE {
        // A face flat on the pad: the centre of the touching stretch.
        return Some(Contact {
            point: Vector2::new(point.x, (lo + hi) / 2.0),
            normal: push,
            corner: None,
            reach,
        });
    }
    let normal = match (corner, edge) {
        (Some(_), _) => push,
        (None, Some(i)) => {
            // The face's inward normal (corners are counter-clockwise).
            let d = corners[(i + 1) % n] - corners[i];
            Vector2::new(-d.y, d.x).normalize()
        }
        (None, None) => push,
    };
    Some(Contact {
        point,
        normal,
        corner,
        reach,
    })
}

/// A polygon's area and centre of area.
pub fn area_and_centre(outline: &[Vector2<f64>]) -> (f64, Vector2<f64>) {
    let n = outline.len();
    let (mut area, mut moment) = (0.0, Vector2::zeros());
    for i in 0..n {
        let (a, b) = (outline[i], outline[(i + 1) % n]);
        let w = cross(&a, &b) / 2.0;
        area += w;
        moment += (a + b) * (w / 3.0);
    }
    (area, if area != 0.0 { moment / area } else { moment })
}

fn extent(outline: &[Vector2<f64>]) -> f64 {
    outline.iter().map(|v| v.norm()).fold(0.0, f64::max)
}

/// The mean distance of a convex polygon's points from the origin (its
/// centre), by the midpoint rule on each fan triangle split 32 × 32.
fn mean_distance(outline: &[Vector2<f64>]) -> f64 {
    let n = outline.len();
    let k = 32;
    let (mut total, mut area) = (0.0, 0.0);
    for i in 0..n {
        let (a, b) = (outline[i], outline[(i + 1) % n]);
        // The triangle (0, a, b) in barycentric cells of equal area.
        let cell = cross(&a, &b) / 2.0 / (k * k) as f64;
        for u in 0..k {
            for v in 0..k - u {
                for (du, dv) in [(1.0 / 3.0, 1.0 / 3.0), (2.0 / 3.0, 2.0 / 3.0)] {
                    if u + v == k - 1 && du > 0.5 {
                        continue; // the upper triangles stop one row short
                    }
                    let (s, t) = ((u as f64 + du) / k as f64, (v as f64 + dv) / k as f64);
                    total += (a * s + b * t).norm() * cell;
                    area += cell;
                }
            }
        }
    }
    total / area
}

impl SqueezeModel {
    /// A box of full sides `size_x × size_y` between pads `pad_width` wide
    /// with friction `pad_friction`, default noise and a 0.04 mm
    /// penetration (the sim cell at 30 N).
    pub fn new(size_x: f64, size_y: f64, pad_width: f64, pad_friction: f64) -> SqueezeModel {
        let (a, b) = (size_x / 2.0, size_y / 2.0);
        let outline = vec![
            Vector2::new(a, b),
            Vector2::new(-a, b),
            Vector2::new(-a, -b),
            Vector2::new(a, -b),
        ];
        let mut model = Self::polygon(&outline, pad_width, pad_friction)
            .expect("a rectangle of positive sides is a convex polygon");
        model.friction_radius = friction_radius(a, b);
        model
    }

    /// A convex footprint (counter-clockwise corners around its centre of
    /// area, in the part's planar frame) between pads `pad_width` wide with
    /// friction `pad_friction`; `None` unless it is a convex polygon of
    /// positive area centred on its centre of area.
    ///
    /// ```
    /// use nalgebra::{Vector2, Vector3};
    /// use sigmatask::estimate::grasp::{SqueezeKind, SqueezeModel};
    /// // A hexagon 40 mm across flats: three ways to hold it, 60° apart.
    /// let r = 0.020 / 30f64.to_radians().cos();
    /// let hexagon: Vec<_> = (0..6).map(|k| {
    ///     let a = (60.0 * k as f64).to_radians();
    ///     Vector2::new(r * a.cos(), r * a.sin())
    /// }).collect();
    /// // Slippery pads turn it from 20° (a corner near each pad) to 30°,
    /// // a flat on each pad.
    /// let model = SqueezeModel::polygon(&hexagon, 0.02, 0.3).unwrap();
    /// let end = model.squeeze(&Vector3::new(0.002, 0.0, 20f64.to_radians()));
    /// assert_eq!(end.kind, SqueezeKind::Aligned);
    /// assert!((end.state.z - 30f64.to_radians()).abs() < 1e-9);
    /// assert!((end.width - (0.040 - 0.04e-3)).abs() < 1e-9);
    /// // At μ = 0.8 the line between the two corners lies inside both
    /// // friction cones: it jams where it is.
    /// let sticky = SqueezeModel::polygon(&hexagon, 0.02, 0.8).unwrap();
    /// let end = sticky.squeeze(&Vector3::new(0.002, 0.0, 20f64.to_radians()));
    /// assert_eq!(end.kind, SqueezeKind::Jammed);
    /// ```
    pub fn polygon(
        outline: &[Vector2<f64>],
        pad_width: f64,
        pad_friction: f64,
    ) -> Option<SqueezeModel> {
        let n = outline.len();
        if n < 3 || outline.iter().any(|v| !v.iter().all(|c| c.is_finite())) {
            return None;
        }
        // Convex and counter-clockwise: every turn to the left.
        let convex = (0..n).all(|i| {
            let (a, b, c) = (outline[i], outline[(i + 1) % n], outline[(i + 2) % n]);
            cross(&(b - a), &(c - b)) > 0.0
        });
        let (area, centre) = area_and_centre(outline);
        if !convex || area <= 0.0 || centre.norm() > 1e-9 * extent(outline).max(1e-9) + 1e-12 {
            return None;
        }
        let mut flat: Vec<f64> = (0..n)
            .map(|i| {
                let e = outline[(i + 1) % n] - outline[i];
                (std::f64::consts::FRAC_PI_2 - e.y.atan2(e.x)).rem_euclid(std::f64::consts::PI)
            })
            .map(|f| {
                if f >= std::f64::consts::PI - 1e-15 {
                    0.0
                } else {
                    f
                }
            })
            .collect();
        flat.sort_by(f64::total_cmp);
        flat.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        let step = std::f64::consts::PI / flat.len() as f64;
        let flat_every = flat
            .iter()
            .enumerate()
            .all(|(k, f)| (f - flat[0] - k as f64 * step).abs() < 1e-9)
            .then_some((flat[0], step));
        Some(SqueezeModel {
            outline: outline.to_vec(),
            flat,
            flat_every,
            friction_radius: mean_distance(outline),
            pad_half_width: pad_width / 2.0,
            pad_friction,
            penetration: 0.04e-3,
            noise: SqueezeNoise::default(),
        })
    }

    /// The footprint's corners, counter-clockwise, around its centre.
    pub fn outline(&self) -> &[Vector2<f64>] {
        &self.outline
    }

    /// The limit surface's radius `c` (m).
    pub fn friction_radius(&self) -> f64 {
        self.friction_radius
    }

    /// The width of the footprint along the jaws' closing direction at yaw
    /// `theta`.
    fn width_at(&self, theta: f64) -> f64 {
        self.width_turned(&rotation(theta))
    }

    /// The width along the closing direction of the footprint turned by `r`.
    fn width_turned(&self, r: &Matrix2<f64>) -> f64 {
        let (lo, hi) = self
            .outline
            .iter()
            .map(|v| (r * v).x)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(x), hi.max(x))
            });
        hi - lo
    }

    /// The next yaw past `z` (in the direction of `sign`) at which an edge
    /// lies flat on the pads.
    fn next_flat(&self, z: f64, sign: f64) -> f64 {
        if let Some((first, step)) = self.flat_every {
            let at = (z - first) / step;
            return first
                + if sign > 0.0 {
                    (at + 1e-12).floor() * step + step
                } else {
                    (at - 1e-12).ceil() * step - step
                };
        }
        let pi = std::f64::consts::PI;
        let tolerance = 1e-12 * std::f64::consts::FRAC_PI_2;
        self.flat
            .iter()
            .map(|&f| {
                if sign > 0.0 {
                    f + (((z + tolerance - f) / pi).floor() + 1.0) * pi
                } else {
                    f + (((z - tolerance - f) / pi).ceil() - 1.0) * pi
                }
            })
            .fold(
                if sign > 0.0 {
                    f64::INFINITY
                } else {
                    f64::NEG_INFINITY
                },
                |best, c| if sign > 0.0 { best.min(c) } else { best.max(c) },
            )
    }

    /// The contacts of the pads on each side (right: at +x, pushing towards
    /// −x; left: at −x) with the box, for pad faces spanning `|y| ≤ p`;
    /// `None` where the box does not reach into the pad's span. The corners
    /// are placed once for both.
    fn contacts(&self, s: &Vector3<f64>, p: f64) -> (Option<Contact>, Option<Contact>) {
        // The corners where the state puts them: in an array for the common
        // footprints (a box's 4, a hexagon's 6), so that the search below is
        // compiled for their count.
        let (r, centre) = (rotation(s.z), s.xy());
        let place = |v: &Vector2<f64>| centre + r * v;
        // A convex footprint offers at most its corners and four crossings
        // of the span's borders.
        let empty: Candidate = (0.0, Vector2::zeros(), None, None);
        let both = |corners: &[Vector2<f64>], store: &mut [Candidate]| {
            (
                contact_among(corners, store, 1.0, p),
                contact_among(corners, store, -1.0, p),
            )
        };
        match self.outline.len() {
            4 => both(
                &std::array::from_fn::<_, 4, _>(|i| place(&self.outline[i])),
                &mut [empty; 8],
            ),
            6 => both(
                &std::array::from_fn::<_, 6, _>(|i| place(&self.outline[i])),
                &mut [empty; 10],
            ),
            n => both(
                &self.outline.iter().map(place).collect::<Vec<_>>(),
                &mut vec![empty; n + 4],
            ),
        }
    }

    /// One quasi-static step: the pad on `side` moves `delta` towards the
    /// mid-line, pushing the box through `contact`.
    fn push(&self, s: &mut Vector3<f64>, contact: &Contact, side: f64, delta: f64, c2: f64) {
        let v_pad = Vector2::new(-side, 0.0);
        let r = contact.point - s.xy();
        let q = Vector2::new(-r.y, r.x);
        // Contact-point velocity of the box per unit force at the contact,
        // through the limit surface: v = A f.
        let a = Matrix2::identity() + q * q.transpose() / c2;
        let n = contact.normal;
        let t = Vector2::new(-n.y, n.x);
        let stick = a.try_inverse().map(|inv| inv * v_pad);
        let force = match stick {
            Some(f) if f.dot(&n) > 0.0 && f.dot(&t).abs() <= self.pad_friction * f.dot(&n) => f,
            Some(f) => {
                // Slides: the force on the edge of the friction cone, scaled
                // so the contact keeps pace with the pad along the normal.
                let edge = n + t * self.pad_friction * f.dot(&t).signum();
                let along = (a * edge).dot(&n);
                if along <= 1e-12 {
                    return;
                }
                edge * (v_pad.dot(&n) / along)
            }
            None => return,
        };
        let omega = cross(&r, &force) / c2;
        s.x += force.x * delta;
        // A face that comes flat onto the pad stays there (a line contact
        // pushes without turning): the turn stops at the next yaw where an
        // edge lies flat (every 90° for a box).
        let turn = omega * delta;
        let next_flat = self.next_flat(s.z, turn.signum());
        s.z = if (s.z + turn - next_flat) * turn.signum() > 0.0 {
            next_flat
        } else {
            s.z + turn
        };
        // A corner on the pad's face drags the box along the jaws as it
        // pivots. A pad edge on a tilted face does not: the sim cell's boxes
        // pushed that way end within 0.9 mm of their starting y where a
        // sticking contact would drag them 2 mm (the edge slides along the
        // face); `SqueezeNoise::y_per_turn` carries the residual.
        if contact.corner.is_some() {
            s.y += force.y * delta;
        }
    }

    /// The nearest minimum of the width function in the squeeze's basin:
    /// `(θ_final, width)`. The width function of a convex footprint is
    /// smooth between the yaws where an edge lies flat and kinks upward
    /// there, so its minima are at those yaws: from `theta`, descend to the
    /// next one downhill until both sides rise (Goldberg's squeeze
    /// function; for a box, the basins split at `atan(b/a)`).
    fn settle(&self, theta: f64) -> (f64, f64) {
        let h = 1e-7;
        let (ahead, behind) = (rotation(h), rotation(-h));
        let mut at = theta;
        for _ in 0..2 * self.outline.len() + 2 {
            let r = rotation(at);
            let (left, here, right) = (
                self.width_turned(&(r * behind)),
                self.width_turned(&r),
                self.width_turned(&(r * ahead)),
            );
            if left >= here && right >= here {
                break;
            }
            let sign = if right < left { 1.0 } else { -1.0 };
            at = self.next_flat(at, sign);
        }
        // Snap onto the flat yaw nearest (it is one, up to rounding).
        let pi = std::f64::consts::PI;
        let snapped = self
            .flat
            .iter()
            .map(|&f| f + ((at - f) / pi).round() * pi)
            .min_by(|a, b| (a - at).abs().total_cmp(&(b - at).abs()))
            .unwrap_or(at);
        (snapped, self.width_at(snapped))
    }

    /// The nominal squeeze from planar state `s0`: no noise, the pads'
    /// edges where they are.
    ///
    /// ```
    /// use nalgebra::Vector3;
    /// use sigmatask::estimate::grasp::{SqueezeKind, SqueezeModel};
    /// let model = SqueezeModel::new(0.02, 0.05, 0.02, 0.8);
    /// // 20° off and 3 mm off-centre: turned square and centred.
    /// let end = model.squeeze(&Vector3::new(0.003, 0.0, 20f64.to_radians()));
    /// assert_eq!(end.kind, SqueezeKind::Aligned);
    /// assert!(end.state.x.abs() < 1e-9 && end.state.z.abs() < 1e-9);
    /// assert!((end.width - 0.01996).abs() < 1e-9);
    /// // 60° off: a corner on each pad face holds it where it is.
    /// assert_eq!(model.squeeze(&Vector3::new(0.0, 0.0, 60f64.to_radians())).kind, SqueezeKind::Jammed);
    /// ```
    pub fn squeeze(&self, s0: &Vector3<f64>) -> Squeeze {
        self.run(s0, self.pad_half_width)
    }

    /// A draw of the stochastic squeeze: the pads' effective edges, then
    /// the residual spread of [`SqueezeNoise`].
    ///
    /// ```
    /// use nalgebra::Vector3;
    /// use rand::SeedableRng;
    /// use sigmatask::estimate::grasp::SqueezeModel;
    /// let model = SqueezeModel::new(0.02, 0.05, 0.02, 0.8);
    /// let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    /// let end = model.squeeze_noisy(&Vector3::new(0.002, 0.001, 0.1), &mut rng);
    /// assert!(end.state.x.abs() < 0.3e-3 && end.state.z.abs() < 0.01);
    /// ```
    pub fn squeeze_noisy<R: Rng + ?Sized>(&self, s0: &Vector3<f64>, rng: &mut R) -> Squeeze {
        let mut normal = || rng.sample::<f64, _>(StandardNormal);
        let noise = self.noise;
        let p = (self.pad_half_width + noise.edge * normal()).max(1e-4);
        let mut end = self.run(s0, p);
        match end.kind {
            SqueezeKind::Aligned => {
                let turned = (end.state.z - s0.z).abs();
                let pivot = (end.state.y - s0.y).abs();
                let sigma_y =
                    noise.aligned_y + noise.pivot_fraction * pivot + noise.y_per_turn * turned;
                let sigma_x = noise.aligned_x + noise.aligned_x_per_turn * turned;
                let sigma_yaw = noise.aligned_yaw + noise.aligned_yaw_per_turn * turned;
                end.state.x += sigma_x * normal();
                end.state.y += sigma_y * normal();
                end.state.z += sigma_yaw * normal();
            }
            SqueezeKind::Jammed => {
                end.state.y += noise.jammed_y * normal();
                end.state.z += noise.jammed_yaw * normal();
                end.width = self.gap(&end.state, p) - self.penetration;
            }
            SqueezeKind::Missed => {}
        }
        end
    }

    /// The distance between the pads when both touch the box at `s`.
    fn gap(&self, s: &Vector3<f64>, p: f64) -> f64 {
        match self.contacts(s, p) {
            (Some(r), Some(l)) => r.reach + l.reach,
            _ => 0.0,
        }
    }

    fn run(&self, s0: &Vector3<f64>, p: f64) -> Squeeze {
        let missed = Squeeze {
            state: *s0,
            width: 0.0,
            kind: SqueezeKind::Missed,
        };
        let (Some(right), Some(left)) = self.contacts(s0, p) else {
            return missed;
        };
        let c = self.friction_radius;
        let c2 = c * c;
        let mut s = *s0;
        // The nearer pad touches first, at pad offset d; both close at the
        // same rate, so the box is pushed until the far pad touches.
        let (pusher, far) = if right.reach >= left.reach {
            (1.0, -1.0)
        } else {
            (-1.0, 1.0)
        };
        let mut d = right.reach.max(left.reach);
        let limit = 20_000;
        for _ in 0..limit {
            let (right, left) = self.contacts(&s, p);
            let (far_contact, pushing) = if far > 0.0 {
                (right, left)
            } else {
                (left, right)
            };
            let Some(far_contact) = far_contact else {
                return Squeeze { state: s, ..missed };
            };
            let gap = d - far_contact.reach;
            if gap <= CONTACT_GAP {
                break;
            }
            // The box moves towards the far pad as the far pad moves in.
            let delta = PUSH_STEP.min(gap / 2.0);
            let Some(contact) = pushing else {
                return Squeeze { state: s, ..missed };
            };
            self.push(&mut s, &contact, pusher, delta, c2);
            d -= delta;
        }
        let (Some(right), Some(left)) = self.contacts(&s, p) else {
            return Squeeze { state: s, ..missed };
        };
        let (theta_final, aligned_width) = self.settle(s.z);
        // Within a degree of square the pads' compliance lays the face flat.
        let already = (s.z - theta_final).abs() < ALIGNED_WITHIN;
        let cone = self.pad_friction.atan();
        let line = (right.point - left.point).normalize();
        let inside = |v: Vector2<f64>, n: Vector2<f64>| v.dot(&n).clamp(-1.0, 1.0).acos() <= cone;
        let jammed = !already && inside(line, left.normal) && inside(-line, right.normal);
        if jammed {
            let held = Vector3::new(0.0, s.y, s.z);
            return Squeeze {
                state: held,
                width: self.gap(&held, p) - self.penetration,
                kind: SqueezeKind::Jammed,
            };
        }
        // A corner pinned on one pad's face while the other contact slides:
        // the box pivots about it, so that corner keeps its place along the
        // jaws.
        let y = match (right.corner, left.corner) {
            (Some(i), None) | (None, Some(i)) => {
                let (pinned, corner) = if right.corner.is_some() {
                    (right.point, i)
                } else {
                    (left.point, i)
                };
                pinned.y - (rotation(theta_final) * self.outline[corner]).y
            }
            _ => s.y,
        };
        Squeeze {
            state: Vector3::new(0.0, y, theta_final),
            width: aligned_width - self.penetration,
            kind: SqueezeKind::Aligned,
        }
    }
}

/// The planar state `(x, y, θ)` of a gripper-frame pose: its position in
/// the gripper's xy plane and the angle of its x axis there.
///
/// ```
/// use nalgebra::{Isometry3, Vector3};
/// use sigmatask::estimate::grasp::planar_state;
/// let pose = Isometry3::new(Vector3::new(0.001, 0.002, -0.03), Vector3::z() * 0.3);
/// assert!((planar_state(&pose) - Vector3::new(0.001, 0.002, 0.3)).norm() < 1e-12);
/// ```
pub fn planar_state(pose: &Isometry3<f64>) -> Vector3<f64> {
    let r = pose.rotation.to_rotation_matrix();
    Vector3::new(
        pose.translation.x,
        pose.translation.y,
        r[(1, 0)].atan2(r[(0, 0)]),
    )
}

/// `pose` moved in the gripper's xy plane from planar state `from` to
/// `to`: turned about the gripper's z by the change of θ, height and tilt
/// kept.
///
/// ```
/// use nalgebra::{Isometry3, Vector3};
/// use sigmatask::estimate::grasp::{moved, planar_state};
/// let pose = Isometry3::new(Vector3::new(0.001, 0.002, -0.03), Vector3::new(0.01, 0.0, 0.3));
/// let to = Vector3::new(0.0, 0.004, 0.0);
/// let after = moved(&pose, &planar_state(&pose), &to);
/// assert!((planar_state(&after) - to).norm() < 1e-12);
/// assert_eq!(after.translation.z, -0.03);
/// ```
pub fn moved(pose: &Isometry3<f64>, from: &Vector3<f64>, to: &Vector3<f64>) -> Isometry3<f64> {
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), to.z - from.z);
    Isometry3::from_parts(
        Translation3::new(to.x, to.y, pose.translation.z),
        turn * pose.rotation,
    )
}

/// What the measured width did to the belief.
#[derive(Debug, Clone, PartialEq)]
pub enum GraspUpdate {
    /// The particles moved by the squeeze and weighted by the width.
    Updated(GraspPosterior),
    /// No particle predicts a width near the measured one.
    Inconsistent {
        /// The measured width (m).
        measured: f64,
        /// The nearest predicted width (m).
        nearest: f64,
    },
}

/// The held belief after a grasp, with what the filter saw.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspPosterior {
    /// The particles, gripper frame.
    pub particles: Particles,
    /// The effective sample size after weighting, before any resampling.
    pub ess: f64,
    /// Whether the particles were resampled (ESS below N/2).
    pub resampled: bool,
    /// For each particle, the prior particle it descends from (the
    /// identity when not resampled): whatever rides along with a particle
    /// follows it through this.
    pub ancestors: Vec<usize>,
    /// Posterior mass of each outcome: aligned, jammed, missed.
    pub outcome_mass: [f64; 3],
    /// How each particle's squeeze ended.
    pub kinds: Vec<SqueezeKind>,
    /// `log p(width | prior)`.
    pub log_evidence: f64,
}

impl GraspPosterior {
    /// The posterior given that the squeeze did not end `kind`: those
    /// particles dropped (with their ancestors), the rest reweighted.
    /// `outcome_mass`, `ess` and `log_evidence` stay those of the whole
    /// filter. `None` when every particle ended so.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3, Vector3};
    /// use rand::SeedableRng;
    /// use sigmatask::belief::PoseGaussian;
    /// use sigmatask::estimate::grasp::{update, GraspUpdate, SqueezeKind, SqueezeModel};
    /// // 45° ± 10° of yaw: some squeezes turn the box square, some jam it.
    /// let prior = PoseGaussian::new(
    ///     Isometry3::rotation(Vector3::z() * 45f64.to_radians()),
    ///     Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 0.03)), Matrix3::identity() * 1e-8).unwrap();
    /// let particles = prior.sample(2000, &mut rand::rngs::StdRng::seed_from_u64(1));
    /// let model = SqueezeModel::new(0.02, 0.05, 0.02, 0.8);
    /// let GraspUpdate::Updated(post) = update(&particles, &model, 0.02, 5e-3, 7) else { panic!() };
    /// assert!(post.outcome_mass[0] > 0.0 && post.outcome_mass[1] > 0.0);
    /// let all = post.particles.len();
    /// let square = post.without(SqueezeKind::Jammed).unwrap();
    /// assert!(square.kinds.iter().all(|k| *k != SqueezeKind::Jammed));
    /// assert_eq!(square.ancestors.len(), square.particles.len());
    /// assert!(square.particles.len() < all);
    /// ```
    pub fn without(self, kind: SqueezeKind) -> Option<GraspPosterior> {
        let keep: Vec<usize> = (0..self.kinds.len())
            .filter(|&i| self.kinds[i] != kind)
            .collect();
        if keep.is_empty() {
            return None;
        }
        let poses = keep.iter().map(|&i| self.particles.poses()[i]).collect();
        let log_w = keep
            .iter()
            .map(|&i| self.particles.weights().log_values()[i])
            .collect();
        let particles = Particles::from_log_weights(poses, log_w).ok()?;
        Some(GraspPosterior {
            particles,
            ancestors: keep.iter().map(|&i| self.ancestors[i]).collect(),
            kinds: keep.iter().map(|&i| self.kinds[i]).collect(),
            ..self
        })
    }
}

/// Particles per independently seeded chunk: the result does not depend on
/// the number of threads.
const CHUNK: usize = 512;

/// The grasp filter: each particle (a gripper-frame pose of the box) is
/// squeezed by a draw of the model, weighted by the measured width with
/// `σ_d = sigma_width`, and the set is resampled when the effective sample
/// size falls below N/2. Seeded: the same inputs give the same posterior
/// on any number of threads.
///
/// ```
/// use nalgebra::{Isometry3, Matrix3, Vector3};
/// use rand::SeedableRng;
/// use sigmatask::belief::PoseGaussian;
/// use sigmatask::estimate::grasp::{update, GraspUpdate, SqueezeModel};
/// let prior = PoseGaussian::new(Isometry3::translation(0.0, 0.0, -0.03),
///     Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 0.003)), Matrix3::identity() * 4e-6).unwrap();
/// let particles = prior.sample(2000, &mut rand::rngs::StdRng::seed_from_u64(1));
/// let model = SqueezeModel::new(0.02, 0.05, 0.02, 0.8);
/// let GraspUpdate::Updated(post) = update(&particles, &model, 0.02, 0.5e-3, 7) else { panic!() };
/// let fit = post.particles.fit_gaussian().unwrap();
/// assert!(fit.cov_trans()[(0, 0)].sqrt() < 0.1e-3); // 2 mm across the jaws → < 0.1 mm
/// // A width no particle predicts is reported, not averaged into NaN.
/// assert!(matches!(update(&particles, &model, 0.035, 0.5e-3, 7), GraspUpdate::Inconsistent { .. }));
/// ```
pub fn update(
    prior: &Particles,
    model: &SqueezeModel,
    measured: f64,
    sigma_width: f64,
    seed: u64,
) -> GraspUpdate {
    let poses = prior.poses();
    let predicted: Vec<(Isometry3<f64>, Squeeze)> = poses
        .par_chunks(CHUNK)
        .enumerate()
        .flat_map_iter(|(chunk, slice)| {
            let mut rng = StdRng::seed_from_u64(
                seed ^ (chunk as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            );
            slice
                .iter()
                .map(|pose| {
                    let from = planar_state(pose);
                    let end = model.squeeze_noisy(&from, &mut rng);
                    (moved(pose, &from, &end.state), end)
                })
                .collect::<Vec<_>>()
        })
        .collect();
    let sigma = sigma_width.max(1e-9);
    let log_likelihoods: Vec<f64> = predicted
        .iter()
        .map(|(_, end)| {
            let r = (measured - end.width) / sigma;
            -0.5 * r * r
        })
        .collect();
    let nearest = predicted
        .iter()
        .map(|(_, end)| end.width)
        .min_by(|a, b| (a - measured).abs().total_cmp(&(b - measured).abs()))
        .unwrap_or(0.0);
    // Beyond 8σ from every prediction the measurement contradicts the
    // belief (a likelihood of e^-32 is no evidence for anything).
    if !measured.is_finite() || ((measured - nearest) / sigma).abs() > 8.0 {
        return GraspUpdate::Inconsistent { measured, nearest };
    }
    let mut weights = prior.weights().clone();
    let log_evidence = match weights.update(&log_likelihoods) {
        Update::Updated { log_evidence } => log_evidence,
        Update::Contradicted => return GraspUpdate::Inconsistent { measured, nearest },
    };
    let normalized = weights.normalized();
    let mut outcome_mass = [0.0; 3];
    for ((_, end), w) in predicted.iter().zip(&normalized) {
        let k = match end.kind {
            SqueezeKind::Aligned => 0,
            SqueezeKind::Jammed => 1,
            SqueezeKind::Missed => 2,
        };
        outcome_mass[k] += w;
    }
    let ess = weights.effective_sample_size();
    let kinds_before: Vec<SqueezeKind> = predicted.iter().map(|(_, end)| end.kind).collect();
    let moved_poses: Vec<Isometry3<f64>> = predicted.into_iter().map(|(p, _)| p).collect();
    let n = moved_poses.len();
    let resampled = ess < n as f64 / 2.0;
    let (particles, ancestors) = if resampled {
        let mut rng = StdRng::seed_from_u64(seed.wrapping_add(0x5EED));
        let picks = weights.systematic_indices(n, &mut rng);
        let poses = picks.iter().map(|&i| moved_poses[i]).collect();
        (Particles::uniform(poses), picks)
    } else {
        let particles = Particles::from_log_weights(moved_poses, weights.log_values().to_vec())
            .unwrap_or_else(|_| Particles::uniform(Vec::new()));
        (particles, (0..n).collect())
    };
    let kinds = ancestors.iter().map(|&i| kinds_before[i]).collect();
    GraspUpdate::Updated(GraspPosterior {
        particles,
        ess,
        resampled,
        ancestors,
        outcome_mass,
        kinds,
        log_evidence,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> SqueezeModel {
        SqueezeModel::new(0.02, 0.05, 0.02, 0.8)
    }

    fn hexagon(across_flats: f64) -> Vec<Vector2<f64>> {
        let r = across_flats / 2.0 / (std::f64::consts::PI / 6.0).cos();
        (0..6)
            .map(|k| {
                let a = std::f64::consts::PI / 3.0 * k as f64;
                Vector2::new(r * a.cos(), r * a.sin())
            })
            .collect()
    }

    #[test]
    fn the_polygon_model_is_the_box_model_on_a_rectangle() {
        let boxed = model();
        let polygon = SqueezeModel::polygon(boxed.outline(), 0.02, 0.8).unwrap();
        // The numeric mean distance against the rectangle's closed form.
        let relative = polygon.friction_radius() / boxed.friction_radius() - 1.0;
        assert!(relative.abs() < 2e-4, "{relative}");
        let mut same = polygon.clone();
        same.friction_radius = boxed.friction_radius;
        for i in 0..60 {
            let s0 = Vector3::new(
                0.004 * ((i * 7 % 11) as f64 / 10.0 - 0.5),
                0.003 * ((i * 3 % 7) as f64 / 6.0 - 0.5),
                (-88.0 + 3.0 * i as f64 + 0.21).to_radians(),
            );
            let (a, b) = (boxed.squeeze(&s0), same.squeeze(&s0));
            assert_eq!(a.kind, b.kind, "{s0}");
            assert!(
                (a.state - b.state).norm() < 1e-9,
                "{s0}: {} vs {}",
                a.state,
                b.state
            );
            assert!((a.width - b.width).abs() < 1e-12);
        }
        // Not convex, not counter-clockwise, or off its centre: refused.
        let mut clockwise = boxed.outline().to_vec();
        clockwise.reverse();
        assert!(SqueezeModel::polygon(&clockwise, 0.02, 0.8).is_none());
        let shifted: Vec<_> = boxed
            .outline()
            .iter()
            .map(|v| v + Vector2::new(0.001, 0.0))
            .collect();
        assert!(SqueezeModel::polygon(&shifted, 0.02, 0.8).is_none());
        let dented = [
            Vector2::new(0.01, 0.01),
            Vector2::new(0.0, 0.002),
            Vector2::new(-0.01, 0.01),
            Vector2::new(-0.01, -0.01),
            Vector2::new(0.01, -0.01),
        ];
        assert!(SqueezeModel::polygon(&dented, 0.02, 0.8).is_none());
    }

    #[test]
    fn a_frictionless_hexagon_turns_to_its_nearest_flat() {
        let mut m = SqueezeModel::polygon(&hexagon(0.040), 0.02, 0.0).unwrap();
        m.pad_friction = 0.0;
        let sixty = std::f64::consts::PI / 3.0;
        for i in 0..120 {
            let theta = (-89.0 + 1.5 * i as f64 + 0.37).to_radians();
            let end = m.squeeze(&Vector3::new(0.002, -0.001, theta));
            assert_eq!(end.kind, SqueezeKind::Aligned, "{theta}");
            // Flats every 60° at 30° + k·60°; the basins split at the corners.
            let expected = ((theta - sixty / 2.0) / sixty).round() * sixty + sixty / 2.0;
            assert!(
                (end.state.z - expected).abs() < 1e-9,
                "{theta}: {}",
                end.state.z
            );
            assert!((end.width - (0.040 - m.penetration)).abs() < 1e-9);
            assert!(end.state.x.abs() < 1e-12);
        }
    }

    #[test]
    fn frictionless_jaws_follow_the_squeeze_function() {
        // Goldberg: with no friction the box turns to the nearest minimum
        // of w(θ) = a|sin θ| + b|cos θ| and ends on the mid-line.
        let mut m = model();
        m.pad_friction = 0.0;
        let psi = (25.0f64 / 10.0).atan();
        for i in 0..90 {
            let theta = (-89.0 + 2.0 * i as f64 + 0.37).to_radians();
            for offset in [-0.004, 0.0, 0.003] {
                let end = m.squeeze(&Vector3::new(offset, 0.002, theta));
                assert_eq!(end.kind, SqueezeKind::Aligned, "{theta} {offset}");
                let (expected, width) = if theta.abs() < psi {
                    (0.0, 0.02)
                } else {
                    (theta.signum() * std::f64::consts::FRAC_PI_2, 0.05)
                };
                assert!(
                    (end.state.z - expected).abs() < 1e-12,
                    "{}",
                    theta.to_degrees()
                );
                assert!(end.state.x.abs() < 1e-12);
                assert!((end.width + m.penetration - width).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn friction_jams_a_corner_on_the_pad_face() {
        let m = model();
        // Below the corner-on-face range it aligns; beyond it, it jams
        // (the sim cell: aligned at 46°, jammed at 55–85°).
        for deg in [0.0, 10.0, 20.0, 30.0, 40.0, 45.0, -40.0] {
            let end = m.squeeze(&Vector3::new(0.0, 0.0, f64::to_radians(deg)));
            assert_eq!(end.kind, SqueezeKind::Aligned, "{deg}°");
        }
        for deg in [55.0, 70.0, 85.0, -60.0] {
            let end = m.squeeze(&Vector3::new(0.0, 0.0, f64::to_radians(deg)));
            assert_eq!(end.kind, SqueezeKind::Jammed, "{deg}°");
            // The width is the box's extent across the jaws at that yaw.
            let t = end.state.z;
            let w = 2.0 * (0.01 * t.cos().abs() + 0.025 * t.sin().abs());
            assert!((end.width + m.penetration - w).abs() < 1e-9, "{deg}°");
        }
    }

    #[test]
    fn the_first_pad_turns_the_box_while_it_pushes() {
        // 50° is in the jam range when both pads touch at once; pushed 8 mm
        // by one pad first, the box turns towards the pad and aligns.
        let m = model();
        let centred = m.squeeze(&Vector3::new(0.0, 0.0, 50f64.to_radians()));
        let pushed = m.squeeze(&Vector3::new(0.008, 0.0, 50f64.to_radians()));
        assert_eq!(centred.kind, SqueezeKind::Jammed);
        assert_eq!(pushed.kind, SqueezeKind::Aligned);
    }

    #[test]
    fn a_corner_pinned_on_one_pad_shifts_the_box_along_the_jaws() {
        // Sim cell, 40° with the box 5 mm along the jaws: one corner sits
        // on a pad face and the box pivots about it, ending 11.9 mm further
        // along (measured 11.9; the pivot geometry gives 12.3).
        let m = model();
        let end = m.squeeze(&Vector3::new(0.0, -0.005, 40f64.to_radians()));
        assert_eq!(end.kind, SqueezeKind::Aligned);
        assert!(
            (end.state.y - (-0.0173)).abs() < 1e-3,
            "{} mm",
            end.state.y * 1e3
        );
        // Centred, both contacts slide alike: no shift.
        let centred = m.squeeze(&Vector3::new(0.0, 0.0, 40f64.to_radians()));
        assert!(centred.state.y.abs() < 1e-9);
    }

    #[test]
    fn a_box_beside_the_pads_is_missed() {
        let end = model().squeeze(&Vector3::new(0.0, 0.05, 0.0));
        assert_eq!(end.kind, SqueezeKind::Missed);
        assert_eq!(end.width, 0.0);
    }

    #[test]
    fn the_filter_is_independent_of_the_thread_count() {
        use crate::belief::PoseGaussian;
        use nalgebra::Matrix3;
        let prior = PoseGaussian::new(
            Isometry3::translation(0.0, 0.0, -0.03),
            Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 0.01)),
            Matrix3::identity() * 4e-6,
        )
        .expect("valid");
        let particles = prior.sample(3000, &mut StdRng::seed_from_u64(3));
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool")
                .install(|| update(&particles, &model(), 0.02, 0.5e-3, 11))
        };
        assert_eq!(run(1), run(3));
    }

    #[test]
    fn a_wide_yaw_prior_squeezed_square_keeps_both_ways_round() {
        use crate::belief::{FitConfig, Fitted, PoseGaussian};
        use nalgebra::Matrix3;
        // Yaw σ ≈ 70°: a 20 mm reading means the box is square, either way
        // round (θ = 0 or π); the belief keeps both and the fit says so.
        let prior = PoseGaussian::new(
            Isometry3::new(Vector3::new(0.0, 0.0, -0.03), Vector3::z() * 0.3),
            Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 1.5)),
            Matrix3::identity() * 1e-6,
        )
        .expect("valid");
        let particles = prior.sample(4000, &mut StdRng::seed_from_u64(8));
        let GraspUpdate::Updated(post) = update(&particles, &model(), 0.01996, 0.5e-3, 2) else {
            panic!("consistent");
        };
        assert!(post.outcome_mass[0] > 0.99, "{:?}", post.outcome_mass);
        let report = post.particles.fit(&FitConfig::default()).expect("fits");
        let Fitted::Mixture(components) = &report.fitted else {
            panic!("two modes expected: {:?}", report.diagnostics);
        };
        let shown: Vec<(f64, f64)> = components
            .iter()
            .map(|c| (c.weight, planar_state(c.gaussian.mean()).z))
            .collect();
        // Boxes squared from afar spread more in yaw than those squared from
        // near, so the θ = 0 mode may take two components of its own.
        assert!(components.len() >= 2, "{shown:?}");
        let yaws: Vec<f64> = components
            .iter()
            .map(|c| planar_state(c.gaussian.mean()).z.abs())
            .collect();
        assert!(
            yaws.iter().any(|y| *y < 0.01)
                && yaws.iter().any(|y| (y - std::f64::consts::PI).abs() < 0.01),
            "{yaws:?}"
        );
    }

    #[test]
    fn a_hexagon_squeezed_from_any_yaw_keeps_its_three_ways_round() {
        use crate::belief::PoseGaussian;
        use nalgebra::Matrix3;
        // Yaw σ ≈ 100°, slippery pads: every particle ends with a flat on
        // each pad, at 30°, 90° or 150° (mod 180°), and the 40 mm reading
        // cannot tell them apart: the posterior keeps all three.
        let model = SqueezeModel::polygon(&hexagon(0.040), 0.02, 0.3).unwrap();
        let prior = PoseGaussian::new(
            Isometry3::new(Vector3::new(0.0, 0.0, -0.03), Vector3::z() * 0.2),
            Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 3.0)),
            Matrix3::identity() * 1e-6,
        )
        .expect("valid");
        let particles = prior.sample(4000, &mut StdRng::seed_from_u64(9));
        let GraspUpdate::Updated(post) = update(&particles, &model, 0.03996, 0.5e-3, 2) else {
            panic!("consistent");
        };
        let sixty = std::f64::consts::PI / 3.0;
        let weights = post.particles.weights().normalized();
        let mut mass = [0.0; 3];
        for (pose, w) in post.particles.poses().iter().zip(&weights) {
            let yaw = planar_state(pose).z.rem_euclid(std::f64::consts::PI);
            let k = ((yaw - sixty / 2.0) / sixty).round();
            // On a flat, within the squeeze's residual spread.
            assert!((yaw - (sixty / 2.0 + k * sixty)).abs() < 0.02, "{yaw}");
            mass[(k as usize) % 3] += w;
        }
        assert!(mass.iter().all(|m| *m > 0.2), "{mass:?}");
    }
}
