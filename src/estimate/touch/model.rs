//! The proximity model: a touch reading's distance from the box's faces
//! (edge-aware), misses as evidence, the outlier floor.

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use serde::Serialize;

/// The faces of a box, by index: `+x, −x, +y, −y, +z, −z`.
pub const FACE_NAMES: [&str; 6] = ["+x", "-x", "+y", "-y", "+z", "-z"];

/// The axis and sign of face `f`.
pub(super) fn face_axis(f: usize) -> (usize, f64) {
    (f / 2, if f % 2 == 0 { 1.0 } else { -1.0 })
}

/// The outward normal of face `f` in the part frame.
///
/// ```
/// use nalgebra::Vector3;
/// use sigmatask::estimate::touch::face_normal;
/// assert_eq!(face_normal(3), -Vector3::y());
/// ```
pub fn face_normal(f: usize) -> Vector3<f64> {
    let (axis, sign) = face_axis(f);
    let mut u = Vector3::zeros();
    u[axis] = sign;
    u
}

/// The probe, the part's box and the noise of a reading, as the estimator
/// models them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProximityModel {
    /// Half the box's side lengths (m).
    pub half_extents: Vector3<f64>,
    /// The probe tip's radius (m).
    pub tip_radius: f64,
    /// σ_p: of a reading's position along the face normal (m).
    pub sigma_position: f64,
    /// σ_n: of a reading's normal (rad).
    pub sigma_normal: f64,
    /// The distance (in σ) beyond which a reading counts as an outlier.
    pub outlier_distance: f64,
}

/// What one touch read.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TouchReading {
    /// The probe stopped on a contact.
    Contact {
        /// The tip's centre when the force rose (base frame, m).
        centre: Point3<f64>,
        /// The contact normal, out of the touched surface (base frame).
        normal: Unit<Vector3<f64>>,
    },
    /// The tip went from `from` to `to` (its centre, base frame) without a
    /// contact.
    Miss {
        /// Where the tip's centre started.
        from: Point3<f64>,
        /// Where it stopped.
        to: Point3<f64>,
    },
}

impl ProximityModel {
    /// The squared distance `D²` of a contact reading from face `f` of the
    /// part at `part_from_base` (the inverse of its pose).
    pub(super) fn face_distance2(
        &self,
        f: usize,
        c: &Vector3<f64>,
        n: &Vector3<f64>,
    ) -> (f64, [f64; 4]) {
        let (axis, sign) = face_axis(f);
        let h = &self.half_extents;
        let (j, k) = ((axis + 1) % 3, (axis + 2) % 3);
        // The closest point of the face (a rectangle) to the tip's centre.
        let mut q = *c;
        q[axis] = sign * h[axis];
        q[j] = c[j].clamp(-h[j], h[j]);
        q[k] = c[k].clamp(-h[k], h[k]);
        let v = c - q;
        let over_face = q[j] == c[j] && q[k] == c[k];
        let u = face_normal(f);
        // Over the face the tip's centre lies r out along its normal (or
        // less, pressed in); past an edge it lies r from the edge, and the
        // contact normal points from the edge to it.
        let (gap, expected) = if over_face || v.norm() < 1e-12 {
            (sign * c[axis] - h[axis] - self.tip_radius, u)
        } else {
            (v.norm() - self.tip_radius, v.normalize())
        };
        let dn = n - expected;
        let r = [
            gap / self.sigma_position,
            dn.x / self.sigma_normal,
            dn.y / self.sigma_normal,
            dn.z / self.sigma_normal,
        ];
        (r.iter().map(|v| v * v).sum(), r)
    }

    /// The face that best explains a contact at `centre` with `normal`
    /// (base frame) if the part is at `pose`, and its `D²`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Point3, Vector3, Unit};
    /// use sigmatask::estimate::touch::ProximityModel;
    /// let model = ProximityModel { half_extents: Vector3::new(0.01, 0.02, 0.03), tip_radius: 0.002,
    ///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
    /// // The tip resting on the top face: distance zero from face +z (4).
    /// let (face, d2) = model.contact_distance2(&Isometry3::identity(),
    ///     &Point3::new(0.0, 0.0, 0.032), &Unit::new_normalize(Vector3::z()));
    /// assert_eq!(face, 4);
    /// assert!(d2 < 1e-12);
    /// ```
    pub fn contact_distance2(
        &self,
        pose: &Isometry3<f64>,
        centre: &Point3<f64>,
        normal: &Unit<Vector3<f64>>,
    ) -> (usize, f64) {
        let inverse = pose.inverse();
        let c = (inverse * centre).coords;
        let n = inverse.rotation * normal.into_inner();
        (0..6)
            .map(|f| (f, self.face_distance2(f, &c, &n).0))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, f64::INFINITY))
    }

    /// How deep (m) the tip, swept from `from` to `to`, would have entered
    /// the box at `pose`; zero when it passes clear.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Point3, Vector3};
    /// use sigmatask::estimate::touch::ProximityModel;
    /// let model = ProximityModel { half_extents: Vector3::new(0.01, 0.01, 0.01), tip_radius: 0.001,
    ///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
    /// let through = model.miss_depth(&Isometry3::identity(), &Point3::new(-0.1, 0.0, 0.0), &Point3::new(0.1, 0.0, 0.0));
    /// assert!((through - 0.011).abs() < 1e-6);
    /// let clear = model.miss_depth(&Isometry3::identity(), &Point3::new(-0.1, 0.02, 0.0), &Point3::new(0.1, 0.02, 0.0));
    /// assert_eq!(clear, 0.0);
    /// ```
    pub fn miss_depth(&self, pose: &Isometry3<f64>, from: &Point3<f64>, to: &Point3<f64>) -> f64 {
        let inverse = pose.inverse();
        let a = (inverse * from).coords;
        let b = (inverse * to).coords;
        let h = self.half_extents.add_scalar(self.tip_radius);
        // The depth inside the (inflated) box is concave along the segment:
        // a ternary search finds its largest value.
        let depth = |t: f64| {
            let p = a + (b - a) * t;
            (0..3)
                .map(|i| h[i] - p[i].abs())
                .fold(f64::INFINITY, f64::min)
        };
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        for _ in 0..60 {
            let m1 = lo + (hi - lo) / 3.0;
            let m2 = hi - (hi - lo) / 3.0;
            if depth(m1) < depth(m2) {
                lo = m1;
            } else {
                hi = m2;
            }
        }
        depth(0.5 * (lo + hi))
            .max(depth(0.0))
            .max(depth(1.0))
            .max(0.0)
    }

    /// `D²` of one reading at `pose`.
    pub(super) fn reading_distance2(&self, pose: &Isometry3<f64>, reading: &TouchReading) -> f64 {
        match reading {
            TouchReading::Contact { centre, normal } => {
                self.contact_distance2(pose, centre, normal).1
            }
            TouchReading::Miss { from, to } => {
                let g = self.miss_depth(pose, from, to) / self.sigma_position;
                g * g
            }
        }
    }

    /// The log-likelihood of the readings at `pose`, annealed to `tau`
    /// (`tau = 1` is the model itself): each reading contributes
    /// `ln(e^{−D²/2τ} + e^{−c²/2τ})`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Point3, Vector3, Unit};
    /// use sigmatask::estimate::touch::{ProximityModel, TouchReading};
    /// let model = ProximityModel { half_extents: Vector3::new(0.01, 0.02, 0.03), tip_radius: 0.002,
    ///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
    /// let on_top = TouchReading::Contact { centre: Point3::new(0.0, 0.0, 0.032), normal: Unit::new_normalize(Vector3::z()) };
    /// let here = model.log_likelihood(&Isometry3::identity(), &[on_top], 1.0);
    /// let lower = Isometry3::translation(0.0, 0.0, -1e-4);   // 1σ away
    /// let there = model.log_likelihood(&lower, &[on_top], 1.0);
    /// assert!((here - there - 0.5).abs() < 1e-3);
    /// // Far off, a reading costs no more than an outlier does.
    /// let far = model.log_likelihood(&Isometry3::translation(0.0, 0.0, -0.01), &[on_top], 1.0);
    /// assert!((far - (-8.0)).abs() < 1e-6);
    /// ```
    pub fn log_likelihood(
        &self,
        pose: &Isometry3<f64>,
        readings: &[TouchReading],
        tau: f64,
    ) -> f64 {
        let cap = self.outlier_distance * self.outlier_distance;
        readings
            .iter()
            .map(|reading| {
                let d2 = self.reading_distance2(pose, reading);
                log_add_exp(-d2 / (2.0 * tau), -cap / (2.0 * tau))
            })
            .sum()
    }

    /// The stacked residuals of the readings at `pose` (four per contact at
    /// its best face, one per miss), each scaled by the square root of the
    /// reading's inlier weight.
    pub(super) fn residuals(
        &self,
        pose: &Isometry3<f64>,
        readings: &[TouchReading],
        weights: &[f64],
        faces: Option<&[usize]>,
    ) -> Vec<f64> {
        let inverse = pose.inverse();
        let mut out = Vec::with_capacity(readings.len() * 4);
        for (i, (reading, w)) in readings.iter().zip(weights).enumerate() {
            let s = w.sqrt();
            match reading {
                TouchReading::Contact { centre, normal } => {
                    let c = (inverse * centre).coords;
                    let n = inverse.rotation * normal.into_inner();
                    let r = match faces.and_then(|f| f.get(i)) {
                        Some(&f) => self.face_distance2(f, &c, &n).1,
                        None => (0..6)
                            .map(|f| self.face_distance2(f, &c, &n))
                            .min_by(|a, b| a.0.total_cmp(&b.0))
                            .map(|(_, r)| r)
                            .unwrap_or([0.0; 4]),
                    };
                    out.extend(r.iter().map(|v| v * s));
                }
                TouchReading::Miss { from, to } => {
                    out.push(s * self.miss_depth(pose, from, to) / self.sigma_position);
                }
            }
        }
        out
    }
}

/// `P(Z > s)` for a standard normal `Z` (Abramowitz & Stegun 7.1.26,
/// error below 1.5e-7).
pub(super) fn upper_tail(s: f64) -> f64 {
    let x = s / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erfc = poly * (-x * x).exp();
    let tail = 0.5 * erfc;
    if s >= 0.0 { tail } else { 1.0 - tail }
}

pub(super) fn log_add_exp(a: f64, b: f64) -> f64 {
    let m = a.max(b);
    m + ((a - m).exp() + (b - m).exp()).ln()
}
