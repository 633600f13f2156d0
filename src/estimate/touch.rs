//! Touch localization: a part's pose in six degrees of freedom from the
//! probe's contacts with its faces (Petrovskaya & Khatib 2011, as refined
//! by Nguyen & Pham 2017; `ALGORITHMS.md` §5).
//!
//! **Measurement model** (the proximity model). A touch reads the probe
//! tip's centre `c` when the contact force rose, and the contact normal `n`
//! from the direction of that force. Against face `f` of the part's box at
//! pose `X`, with `c`, `n` taken into the part frame, the reading's
//! distance is
//!
//! ```text
//! D_f(X)² = (|c − q_f(c)| − r)² / σ_p² + |n − m_f(c)|² / σ_n²
//! ```
//!
//! where `q_f(c)` is the point of the face (a rectangle) closest to `c`,
//! `r` the tip radius, and `m_f` the normal the contact would have: the
//! face's outward normal while `c` lies over the face, the direction from
//! the edge to `c` past it (a tip touching an edge sits `r` from the edge,
//! not from the face's plane); `|n − m| = 2 sin(θ/2) ≈ θ`. The reading's distance is the least
//! over the faces. A reading is an outlier with some probability: its
//! likelihood is `e^{−D²/2} + e^{−c²/2}` (`c` = [`ProximityModel::outlier_distance`]),
//! so a wrong contact costs a constant instead of dragging the pose. The
//! box's faces are computed directly rather than through a general shape
//! projection: a box is all a part is, and the closed form is exact.
//!
//! A **miss** (the probe went its whole travel without a contact) is
//! evidence too: a pose at which the swept tip would have entered the box
//! by `g` is penalised as a reading at `g / σ_p`.
//!
//! **Scaling Series.** The search runs in the prior's whitened tangent
//! space (`ξ = L z`, `L Lᵀ = Σ_prior`), where a neighbourhood is a ball:
//! translation and rotation get their own radii through the prior's scale.
//! From a ball of radius δ₀ (4σ), each stage zooms the radius by 2^(−1/6),
//! covers the surviving neighbourhoods evenly (each new sample is tested
//! against the neighbourhoods of the survivors before it), weighs the
//! samples by the likelihood annealed to `τ = (δ/δ*)²` (its σ tempered to
//! the neighbourhood's radius), and prunes by
//! resampling, duplicates dropped. `δ*` is the scale at which the probe's
//! noise is resolved, `σ_p` over the prior's largest translation σ, or
//! coarser ([`ScalingSeries::precision_m`]) when the polish can take over.
//!
//! **Polish.** The survivors locate the mode; the posterior is then made
//! exact: Gauss–Newton on the robust objective (prior and readings, each
//! reading weighted by its probability of being an inlier) from the best
//! survivor, its Laplace covariance, and importance sampling from an
//! inflated Gaussian at the optimum, weighted by the true posterior. The
//! returned particles are therefore weighted samples of the posterior, and
//! their spread is the belief's honest covariance.
//!
//! [`plan_touch`] chooses where to touch next from the current belief:
//! the candidate point on a face that maximises the expected information of
//! a point-on-plane reading, with margins of 3σ from edges, features and
//! the table. [`update_plan_belief`] folds a reading into the planning
//! belief (a Kalman step on the point-on-plane residual), so each touch is
//! planned from what the earlier ones showed.

use crate::belief::{BeliefError, CorrelatedPose, Particles, left_perturbed, so3};
use nalgebra::{DMatrix, DVector, Isometry3, Matrix6, Point3, Unit, Vector3, Vector6};
use rand::{Rng, RngExt};
use rayon::prelude::*;
use serde::Serialize;

/// The faces of a box, by index: `+x, −x, +y, −y, +z, −z`.
pub const FACE_NAMES: [&str; 6] = ["+x", "-x", "+y", "-y", "+z", "-z"];

/// The axis and sign of face `f`.
fn face_axis(f: usize) -> (usize, f64) {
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
    fn face_distance2(&self, f: usize, c: &Vector3<f64>, n: &Vector3<f64>) -> (f64, [f64; 4]) {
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
    fn reading_distance2(&self, pose: &Isometry3<f64>, reading: &TouchReading) -> f64 {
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
    fn residuals(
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
fn upper_tail(s: f64) -> f64 {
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

fn log_add_exp(a: f64, b: f64) -> f64 {
    let m = a.max(b);
    m + ((a - m).exp() + (b - m).exp()).ln()
}

/// The Scaling Series' settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScalingSeries {
    /// M: samples per neighbourhood of the current radius (6 on the real
    /// robot of `ALGORITHMS.md`).
    pub per_neighbourhood: usize,
    /// δ₀: the initial region's radius, in σ of the prior.
    pub region_sigmas: f64,
    /// The most samples one stage may weigh; survivors are resampled
    /// down to fit.
    pub max_samples: usize,
    /// The particles of the returned posterior.
    pub posterior_particles: usize,
    /// The series zooms until it resolves the probe's σ or this (m),
    /// whichever is coarser; the polish takes the mode from there, so the
    /// series need only find its basin.
    pub precision_m: f64,
}

impl Default for ScalingSeries {
    fn default() -> ScalingSeries {
        ScalingSeries {
            per_neighbourhood: 6,
            region_sigmas: 4.0,
            max_samples: 3000,
            posterior_particles: 2000,
            precision_m: 0.3e-3,
        }
    }
}

/// How one reading fits the estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReadingFit {
    /// The face it touched (an index into [`FACE_NAMES`]); `None` for a miss.
    pub face: Option<usize>,
    /// Its distance `D` at the estimate (σ).
    pub distance_sigmas: f64,
    /// Judged a wrong contact: `D` beyond the outlier distance.
    pub outlier: bool,
}

/// The localization's result.
#[derive(Debug, Clone, PartialEq)]
pub struct TouchEstimate {
    /// Weighted samples of the posterior (`base_from_part`).
    pub particles: Particles,
    /// Their mean and full 6 × 6 covariance over `[δR; δt]`.
    pub gaussian: CorrelatedPose,
    /// How each reading fits the mean.
    pub readings: Vec<ReadingFit>,
    /// Stages of the series run.
    pub stages: usize,
    /// Poses whose likelihood was evaluated.
    pub evaluations: usize,
    /// The effective sample size of the returned particles.
    pub effective_sample_size: f64,
    /// The mode came from the series (`false`: from one of the extra
    /// starts, the series having settled elsewhere).
    pub series_mode: bool,
    /// How much less likely (nats of log-posterior) the best rival pose
    /// is: of the series' best samples polished, the best that ends more
    /// than 5σ from the mode. `None`: every one ended at the mode.
    pub rival_nats: Option<f64>,
}

impl TouchEstimate {
    /// The readings judged wrong contacts.
    pub fn outliers(&self) -> usize {
        self.readings.iter().filter(|r| r.outlier).count()
    }

    /// More than one reading is judged a wrong contact: the touches
    /// contradict each other, and the estimate is not to be trusted. (One
    /// wrong contact among redundant touches is outvoted; an early one,
    /// before the touches constrain its direction twice, can mislead the
    /// planner, and then later touches disagree with it: measured, 40
    /// seeds in `tests/touch.rs`.)
    pub fn is_contradictory(&self) -> bool {
        self.outliers() > 1
    }
}

/// Why no estimate could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TouchError {
    /// No reading was given.
    #[error("no touch readings")]
    NoReadings,
    /// A reading holds NaN or infinity.
    #[error("touch reading {0} is not finite")]
    NotFinite(usize),
    /// The model's σ or sizes are not positive and finite.
    #[error("the proximity model needs positive, finite sizes and σ")]
    BadModel,
    /// The posterior could not be represented.
    #[error(transparent)]
    Belief(#[from] BeliefError),
}

/// The prior's whitening: `ξ = L z`.
struct Whitening {
    mean: Isometry3<f64>,
    l: Matrix6<f64>,
    l_inv: Matrix6<f64>,
}

impl Whitening {
    fn new(prior: &CorrelatedPose) -> Whitening {
        // A floor keeps a prior that is exact in some direction invertible
        // (0.1 µm, 0.1 µrad).
        let cov = prior.cov() + Matrix6::identity() * 1e-14;
        let l = cov
            .cholesky()
            .map(|c| c.l())
            .unwrap_or_else(|| crate::belief::covariance::sqrt_psd(&cov));
        let l_inv = l.try_inverse().unwrap_or_else(Matrix6::identity);
        Whitening {
            mean: *prior.mean(),
            l,
            l_inv,
        }
    }

    fn pose(&self, z: &Vector6<f64>) -> Isometry3<f64> {
        let xi = self.l * z;
        perturbed(&self.mean, &xi)
    }

    /// The prior's `−½ zᵀz` at a pose.
    fn log_prior(&self, pose: &Isometry3<f64>) -> f64 {
        let z = self.l_inv * tangent(&self.mean, pose);
        -0.5 * z.norm_squared()
    }
}

fn perturbed(pose: &Isometry3<f64>, xi: &Vector6<f64>) -> Isometry3<f64> {
    left_perturbed(
        pose,
        &Vector3::new(xi[0], xi[1], xi[2]),
        &Vector3::new(xi[3], xi[4], xi[5]),
    )
}

/// The left perturbation `[δR; δt]` that takes `from` to `to`.
fn tangent(from: &Isometry3<f64>, to: &Isometry3<f64>) -> Vector6<f64> {
    let r = so3::log(&(to.rotation * from.rotation.inverse()));
    let t = to.translation.vector - from.translation.vector;
    Vector6::new(r.x, r.y, r.z, t.x, t.y, t.z)
}

/// A uniform draw from the 6-ball of radius `radius`.
fn in_ball<R: Rng + ?Sized>(radius: f64, rng: &mut R) -> Vector6<f64> {
    let g = crate::belief::normal_vector6(rng);
    let u: f64 = rng.random::<f64>();
    g.normalize() * radius * u.powf(1.0 / 6.0)
}

/// Localizes a part from touch readings, starting from the prior belief.
/// All randomness comes from `rng`; the weighing runs in parallel and does
/// not depend on the thread count.
///
/// ```
/// use nalgebra::{Isometry3, Matrix6, Point3, Unit, Vector3, Vector6};
/// use rand::SeedableRng;
/// use sigmatask::belief::CorrelatedPose;
/// use sigmatask::estimate::touch::{localize, ProximityModel, ScalingSeries, TouchReading};
/// let model = ProximityModel { half_extents: Vector3::new(0.03, 0.02, 0.015), tip_radius: 0.002,
///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
/// let truth = Isometry3::translation(0.5, 0.0, 0.015);
/// // Six touches, 3-2-1 on the top, the +x side and the +y side.
/// let touch = |p: Point3<f64>, n: Vector3<f64>| TouchReading::Contact {
///     centre: truth * (p + n * 0.002), normal: Unit::new_normalize(n) };
/// let readings = [
///     touch(Point3::new(-0.02, -0.01, 0.015), Vector3::z()),
///     touch(Point3::new(0.02, -0.01, 0.015), Vector3::z()),
///     touch(Point3::new(0.0, 0.012, 0.015), Vector3::z()),
///     touch(Point3::new(0.03, -0.012, 0.0), Vector3::x()),
///     touch(Point3::new(0.03, 0.012, 0.0), Vector3::x()),
///     touch(Point3::new(0.0, 0.02, 0.0), Vector3::y()),
/// ];
/// let sigmas = Vector6::new(0.05, 0.05, 0.05, 0.004, 0.004, 0.004);
/// let prior = CorrelatedPose::new(Isometry3::translation(0.503, -0.002, 0.016),
///     Matrix6::from_diagonal(&sigmas.component_mul(&sigmas))).unwrap();
/// let mut rng = rand::rngs::StdRng::seed_from_u64(1);
/// let estimate = localize(&prior, &readings, &model, &ScalingSeries::default(), &mut rng).unwrap();
/// let error = (estimate.gaussian.mean().translation.vector - truth.translation.vector).norm();
/// assert!(error < 2e-4, "{error}");
/// ```
pub fn localize<R: Rng + ?Sized>(
    prior: &CorrelatedPose,
    readings: &[TouchReading],
    model: &ProximityModel,
    config: &ScalingSeries,
    rng: &mut R,
) -> Result<TouchEstimate, TouchError> {
    localize_from(prior, readings, model, config, &[], rng)
}

/// [`localize`] with more poses to polish besides the series' best (the
/// planner's own estimate, say): the polished pose of highest posterior
/// wins, so a series that settled in the wrong basin cannot lose a mode
/// another estimate found.
///
/// ```
/// use nalgebra::{Isometry3, Matrix6, Point3, Unit, Vector3};
/// use rand::SeedableRng;
/// use sigmatask::belief::CorrelatedPose;
/// use sigmatask::estimate::touch::{localize_from, ProximityModel, ScalingSeries, TouchReading};
/// let model = ProximityModel { half_extents: Vector3::new(0.03, 0.02, 0.015), tip_radius: 0.002,
///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
/// let on_top = TouchReading::Contact { centre: Point3::new(0.0, 0.0, 0.017), normal: Unit::new_normalize(Vector3::z()) };
/// let prior = CorrelatedPose::new(Isometry3::identity(), Matrix6::identity() * 1e-6).unwrap();
/// let mut rng = rand::rngs::StdRng::seed_from_u64(3);
/// let hint = Isometry3::translation(0.0, 0.0, 0.001);
/// let e = localize_from(&prior, &[on_top], &model, &ScalingSeries::default(), &[hint], &mut rng).unwrap();
/// assert!(e.gaussian.mean().translation.z.abs() < 1e-3);
/// ```
pub fn localize_from<R: Rng + ?Sized>(
    prior: &CorrelatedPose,
    readings: &[TouchReading],
    model: &ProximityModel,
    config: &ScalingSeries,
    starts: &[Isometry3<f64>],
    rng: &mut R,
) -> Result<TouchEstimate, TouchError> {
    if readings.is_empty() {
        return Err(TouchError::NoReadings);
    }
    for (i, r) in readings.iter().enumerate() {
        let finite = match r {
            TouchReading::Contact { centre, normal } => centre
                .coords
                .iter()
                .chain(normal.iter())
                .all(|v| v.is_finite()),
            TouchReading::Miss { from, to } => from
                .coords
                .iter()
                .chain(to.coords.iter())
                .all(|v| v.is_finite()),
        };
        if !finite {
            return Err(TouchError::NotFinite(i));
        }
    }
    let good = |v: f64| v.is_finite() && v > 0.0;
    if !(model.half_extents.iter().all(|v| good(*v))
        && good(model.tip_radius)
        && good(model.sigma_position)
        && good(model.sigma_normal)
        && good(model.outlier_distance))
    {
        return Err(TouchError::BadModel);
    }
    let white = Whitening::new(prior);
    let prior_scale = prior
        .cov()
        .fixed_view::<3, 3>(3, 3)
        .symmetric_eigenvalues()
        .amax()
        .sqrt()
        .max(model.sigma_position);
    let delta0 = config.region_sigmas;
    let delta_star = (model.sigma_position.max(config.precision_m) / prior_scale).min(delta0 / 2.0);
    let zoom = 2f64.powf(-1.0 / 6.0);
    let stages = (6.0 * (delta0 / delta_star).log2()).ceil() as usize;
    let per = ((config.per_neighbourhood as f64) / zoom.powi(6)).ceil() as usize;

    let weigh = |samples: &[Vector6<f64>], tau: f64, with_prior: bool| -> Vec<f64> {
        samples
            .par_iter()
            .map(|z| {
                let pose = white.pose(z);
                let prior_term = if with_prior {
                    -0.5 * z.norm_squared()
                } else {
                    0.0
                };
                prior_term + model.log_likelihood(&pose, readings, tau)
            })
            .collect()
    };

    let mut survivors = vec![Vector6::zeros()];
    let mut radius = delta0;
    let mut evaluations = 0;
    let mut last: (Vec<Vector6<f64>>, Vec<f64>) = (Vec::new(), Vec::new());
    for stage in 0..=stages {
        let final_stage = stage == stages;
        let samples = cover(&survivors, radius, per, delta0, rng);
        if samples.is_empty() {
            break;
        }
        let next = radius * zoom;
        let tau = if final_stage {
            1.0
        } else {
            // The likelihood tempered to a σ of the neighbourhood's
            // radius (in metres, through the prior's scale).
            (next * prior_scale / model.sigma_position).powi(2).max(1.0)
        };
        let log_w = weigh(&samples, tau, final_stage);
        evaluations += samples.len();
        if final_stage {
            last = (samples, log_w);
            break;
        }
        survivors = prune(&samples, &log_w, config.max_samples / per.max(1), rng);
        radius = next;
        last = (samples, log_w);
    }

    // The mode: the best sample of the last stage, polished.
    let (samples, log_w) = last;
    let best = samples
        .iter()
        .zip(&log_w)
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(z, _)| white.pose(z))
        .unwrap_or(white.mean);
    // The series leaves the mode to about its precision: the polish starts
    // with readings counted inliers to a few times that.
    let polish_tau =
        (3.0 * config.precision_m.max(model.sigma_position) / model.sigma_position).powi(2);
    let log_posterior =
        |pose: &Isometry3<f64>| white.log_prior(pose) + model.log_likelihood(pose, readings, 1.0);
    let polished: Vec<(Isometry3<f64>, Matrix6<f64>)> = std::iter::once(best)
        .chain(starts.iter().copied())
        .map(|start| polish(&white, model, readings, start, (None, None), polish_tau))
        .collect();
    let scores: Vec<f64> = polished.iter().map(|(p, _)| log_posterior(p)).collect();
    let winner = (0..polished.len())
        .max_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .unwrap_or(0);
    // The series' own mode, unless another start is clearly better.
    let winner = if scores[winner] > scores[0] + 1.0 {
        winner
    } else {
        0
    };
    let (map, hessian) = polished[winner];
    let series_mode = winner == 0;
    let cov = hessian
        .try_inverse()
        .map(|c| crate::belief::covariance::symmetrized(&c))
        .unwrap_or_else(|| *prior.cov());

    // The series' mass far from the mode: a second explanation.
    // Another explanation: the series' best samples, polished each; a
    // result more than 5σ (of the posterior) from the mode that is nearly
    // as likely is a rival pose the touches cannot rule out.
    let rival_nats = {
        let inv = cov.try_inverse().unwrap_or_else(Matrix6::zeros);
        let mut order: Vec<usize> = (0..samples.len()).collect();
        order.sort_by(|&a, &b| log_w[b].total_cmp(&log_w[a]));
        let best_score = log_posterior(&map);
        order
            .iter()
            .take(RIVAL_CANDIDATES)
            .map(|&i| {
                polish(
                    &white,
                    model,
                    readings,
                    white.pose(&samples[i]),
                    (None, None),
                    polish_tau,
                )
                .0
            })
            .filter(|pose| {
                let d = tangent(&map, pose);
                (d.transpose() * inv * d)[0] > 25.0
            })
            .map(|pose| best_score - log_posterior(&pose))
            .fold(None, |acc: Option<f64>, gap| {
                Some(acc.map_or(gap, |a| a.min(gap)))
            })
    };

    // Importance sampling from an inflated Laplace approximation.
    let inflation = 1.5f64;
    let proposal = crate::belief::covariance::sqrt_psd(&(cov * inflation * inflation));
    let proposal_inv = (cov * inflation * inflation)
        .try_inverse()
        .unwrap_or_else(Matrix6::zeros);
    let draws: Vec<Vector6<f64>> = (0..config.posterior_particles.max(1))
        .map(|_| proposal * crate::belief::normal_vector6(rng))
        .collect();
    let poses: Vec<Isometry3<f64>> = draws.iter().map(|xi| perturbed(&map, xi)).collect();
    let log_weights: Vec<f64> = poses
        .par_iter()
        .zip(draws.par_iter())
        .map(|(pose, xi)| {
            white.log_prior(pose)
                + model.log_likelihood(pose, readings, 1.0)
                + 0.5 * (xi.transpose() * proposal_inv * xi)[0]
        })
        .collect();
    evaluations += poses.len();
    let particles = Particles::from_log_weights(poses, log_weights)?;
    let effective_sample_size = particles.effective_sample_size();
    let gaussian = weighted_gaussian(&particles, &map)?;

    let cap = model.outlier_distance;
    let fits = readings
        .iter()
        .map(|reading| match reading {
            TouchReading::Contact { centre, normal } => {
                let (face, d2) = model.contact_distance2(gaussian.mean(), centre, normal);
                ReadingFit {
                    face: Some(face),
                    distance_sigmas: d2.sqrt(),
                    outlier: d2.sqrt() > cap,
                }
            }
            TouchReading::Miss { .. } => {
                let d = model.reading_distance2(gaussian.mean(), reading).sqrt();
                ReadingFit {
                    face: None,
                    distance_sigmas: d,
                    outlier: d > cap,
                }
            }
        })
        .collect();
    Ok(TouchEstimate {
        particles,
        gaussian,
        readings: fits,
        stages,
        evaluations,
        effective_sample_size,
        rival_nats,
        series_mode,
    })
}

/// An even-density cover of the union of the balls of `radius` around
/// `centres`: `per` draws in each ball, a draw dropped when it falls in the
/// ball of an earlier centre (already covered) or outside the region.
fn cover<R: Rng + ?Sized>(
    centres: &[Vector6<f64>],
    radius: f64,
    per: usize,
    region: f64,
    rng: &mut R,
) -> Vec<Vector6<f64>> {
    let r2 = radius * radius;
    let mut out = Vec::with_capacity(centres.len() * per);
    for (i, centre) in centres.iter().enumerate() {
        for _ in 0..per {
            let z = centre + in_ball(radius, rng);
            if z.norm() > region {
                continue;
            }
            if centres[..i].iter().any(|c| (z - c).norm_squared() < r2) {
                continue;
            }
            out.push(z);
        }
    }
    out
}

/// Survivors of a stage: a systematic resample of the samples by their
/// weights (at most `cap` draws), duplicates dropped.
fn prune<R: Rng + ?Sized>(
    samples: &[Vector6<f64>],
    log_w: &[f64],
    cap: usize,
    rng: &mut R,
) -> Vec<Vector6<f64>> {
    let Ok(weights) = crate::belief::LogWeights::from_log(log_w.to_vec()) else {
        return samples.to_vec();
    };
    let n = samples.len().min(cap.max(1));
    let mut picks = weights.systematic_indices(n, rng);
    picks.sort_unstable();
    picks.dedup();
    picks.into_iter().map(|i| samples[i]).collect()
}

/// Gauss–Newton from `start` on the prior and the readings (iteratively
/// reweighted by each reading's probability of being an inlier): the mode
/// and the Hessian `JᵀJ` of the negative log-posterior there.
fn polish(
    white: &Whitening,
    model: &ProximityModel,
    readings: &[TouchReading],
    start: Isometry3<f64>,
    fixed: (Option<&[f64]>, Option<&[usize]>),
    tau0: f64,
) -> (Isometry3<f64>, Matrix6<f64>) {
    let (fixed_weights, faces) = fixed;
    let cap2 = model.outlier_distance * model.outlier_distance;
    let stacked = |pose: &Isometry3<f64>, weights: &[f64]| -> DVector<f64> {
        let mut r = model.residuals(pose, readings, weights, faces);
        let z = white.l_inv * tangent(&white.mean, pose);
        r.extend(z.iter());
        DVector::from_vec(r)
    };
    // P(inlier) under the mixture e^{−D²/2τ} + e^{−c²/2τ}, annealed from
    // τ₀ to 1 so that a start some σ off does not count every reading an
    // outlier (graduated non-convexity).
    let inlier_weights = |pose: &Isometry3<f64>, tau: f64| -> Vec<f64> {
        if let Some(w) = fixed_weights {
            return w.to_vec();
        }
        readings
            .iter()
            .enumerate()
            .map(|(i, reading)| {
                let d2 = match (reading, faces.and_then(|f| f.get(i))) {
                    (TouchReading::Contact { centre, normal }, Some(&f)) => {
                        let inverse = pose.inverse();
                        model
                            .face_distance2(
                                f,
                                &(inverse * centre).coords,
                                &(inverse.rotation * normal.into_inner()),
                            )
                            .0
                    }
                    _ => model.reading_distance2(pose, reading),
                };
                1.0 / (1.0 + ((d2 / tau - cap2) / 2.0).min(700.0).exp())
            })
            .collect()
    };
    // Steps: 1e-7 rad and 1e-7 m, far below σ_p.
    let h = 1e-7;
    let jacobian = |pose: &Isometry3<f64>, weights: &[f64], r0: &DVector<f64>| -> DMatrix<f64> {
        let mut j = DMatrix::zeros(r0.len(), 6);
        for k in 0..6 {
            let mut xi = Vector6::zeros();
            xi[k] = h;
            let r = stacked(&perturbed(pose, &xi), weights);
            j.set_column(k, &((r - r0) / h));
        }
        j
    };
    let mut pose = start;
    let mut tau = tau0.max(1.0);
    let mut weights = inlier_weights(&pose, tau);
    for _ in 0..40 {
        let r0 = stacked(&pose, &weights);
        let j = jacobian(&pose, &weights, &r0);
        let jtj = j.transpose() * &j;
        let g = j.transpose() * &r0;
        let Some(step) = Matrix6::from_iterator(jtj.iter().cloned())
            .try_inverse()
            .map(|inv| -(inv * Vector6::from_iterator(g.iter().cloned())))
        else {
            break;
        };
        // Halve a step that does not lower the cost (a face change).
        let cost = r0.norm_squared();
        let mut scale = 1.0;
        let mut accepted = false;
        for _ in 0..8 {
            let candidate = perturbed(&pose, &(step * scale));
            if stacked(&candidate, &weights).norm_squared() <= cost {
                pose = candidate;
                accepted = true;
                break;
            }
            scale *= 0.5;
        }
        let annealed = tau <= 1.0;
        tau = (tau / 4.0).max(1.0);
        weights = inlier_weights(&pose, tau);
        if annealed && (!accepted || (step * scale).norm() < 1e-10) {
            break;
        }
    }
    let r0 = stacked(&pose, &weights);
    let j = jacobian(&pose, &weights, &r0);
    let jtj = j.transpose() * &j;
    (pose, Matrix6::from_iterator(jtj.iter().cloned()))
}

/// The weighted mean (Karcher, about `start`) and 6 × 6 covariance of
/// particles.
fn weighted_gaussian(
    particles: &Particles,
    start: &Isometry3<f64>,
) -> Result<CorrelatedPose, BeliefError> {
    let w = particles.weights().normalized();
    let mut mean = *start;
    for _ in 0..20 {
        let step: Vector6<f64> = particles
            .poses()
            .iter()
            .zip(&w)
            .map(|(p, wi)| tangent(&mean, p) * *wi)
            .sum();
        mean = perturbed(&mean, &step);
        if step.norm() < 1e-12 {
            break;
        }
    }
    let sum_w2: f64 = w.iter().map(|v| v * v).sum();
    let mut cov = Matrix6::zeros();
    for (p, wi) in particles.poses().iter().zip(&w) {
        let d = tangent(&mean, p);
        cov += d * d.transpose() * *wi;
    }
    cov /= (1.0 - sum_w2).max(1e-12);
    CorrelatedPose::new(mean, crate::belief::covariance::symmetrized(&cov))
}

// ---------------------------------------------------------------------------
// Planning
// ---------------------------------------------------------------------------

/// A feature to keep clear of: a circle on a face (part frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Keepout {
    /// The face it is on.
    pub face: usize,
    /// Its centre (part frame, m).
    pub centre: Point3<f64>,
    /// Its radius (m).
    pub radius: f64,
    /// It stands out of the face (a pin): the tip must clear it by 3σ all
    /// along its approach, since touching it is a collision, not a miss.
    pub solid: bool,
}

/// Where the probe may go, as the planner needs it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TouchSetting {
    /// The part and probe.
    pub model: ProximityModel,
    /// Features on faces (pins, holes) the tip must not land on.
    pub keepouts: Vec<Keepout>,
    /// The table's height (base z, m): no touch below it, none on a face
    /// that looks down.
    pub table_z: f64,
    /// How far below the hand's lowest point the tip's centre reaches (m):
    /// a side touch lower than this below the part's top would bring the
    /// hand onto the part.
    pub reach: f64,
    /// Free travel before the expected contact (m), on top of 3σ.
    pub clearance: f64,
    /// How far features (pins) stand above the box's top (m): the hand
    /// keeps clear of them too.
    pub stand_out: f64,
}

/// The series' best samples polished in search of a rival pose.
const RIVAL_CANDIDATES: usize = 6;

/// Added to a contact's expected spread before it is gated (m): the
/// planner's linear prediction is no better than this.
const GATE_FLOOR: f64 = 0.1e-3;

/// The least reading σ the planner judges information with (m).
const PLANNING_SIGMA: f64 = 0.5e-3;

/// One planned touch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TouchPlan {
    /// The face to touch.
    pub face: usize,
    /// The point to touch on it (part frame, m).
    pub point_in_part: Point3<f64>,
    /// Where the tip's centre starts (base frame, m).
    pub start: Point3<f64>,
    /// The direction of the approach (base frame): into the face.
    pub direction: Unit<Vector3<f64>>,
    /// How far it may go (m).
    pub travel: f64,
    /// The expected information of the reading (nats).
    pub information: f64,
}

/// The height (base z) of the highest corner of a box with half-extents
/// `half` at `pose`.
///
/// ```
/// use nalgebra::{Isometry3, Vector3};
/// use sigmatask::estimate::touch::highest_corner;
/// let standing = Isometry3::translation(0.5, 0.0, 0.055);
/// assert!((highest_corner(&standing, &Vector3::new(0.01, 0.025, 0.055)) - 0.11).abs() < 1e-12);
/// ```
pub fn highest_corner(pose: &Isometry3<f64>, half: &Vector3<f64>) -> f64 {
    (0..8)
        .map(|i| {
            let corner = Vector3::new(
                if i & 1 == 0 { half.x } else { -half.x },
                if i & 2 == 0 { half.y } else { -half.y },
                if i & 4 == 0 { half.z } else { -half.z },
            );
            (pose * Point3::from(corner)).z
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The direction to approach a face whose outward normal is `n` (base
/// frame): vertical for a face within 25° of looking up, horizontal for
/// one within 25° of looking sideways, `−n` otherwise.
fn approach_direction(n: &Vector3<f64>) -> Vector3<f64> {
    let limit = 25f64.to_radians().cos();
    if n.z > limit {
        -Vector3::z()
    } else if n.z.abs() < (1.0 - limit * limit).sqrt() {
        -Vector3::new(n.x, n.y, 0.0).normalize()
    } else {
        -n
    }
}

/// The linearised point-on-plane reading of touching `point` (part frame)
/// on face `f` of the part at `mean`: `H` with `δd = H ξ` for the left
/// perturbation `ξ = [δR; δt]`, and the face's normal in the base.
fn plane_jacobian(
    mean: &Isometry3<f64>,
    f: usize,
    point: &Point3<f64>,
) -> (Vector6<f64>, Vector3<f64>) {
    let n = mean.rotation * face_normal(f);
    let a = mean.rotation * point.coords;
    let an = a.cross(&n);
    (Vector6::new(an.x, an.y, an.z, n.x, n.y, n.z), n)
}

/// The next touch: of a grid of candidate points on the faces that do not
/// look down, the one whose reading is expected to tell the most about the
/// pose: the information of a point-on-plane reading,
/// `½ ln(1 + HΣHᵀ/σ²)`, times the chance that the tip lands on the face
/// (clear of its edges and keep-outs under the belief). Candidates with
/// less than 1σ of room, too near the table or an earlier touch, or that
/// would bring the hand onto the part, are never chosen; `None` when no
/// candidate is left.
///
/// ```
/// use nalgebra::{Isometry3, Matrix6, Vector3};
/// use sigmatask::belief::CorrelatedPose;
/// use sigmatask::estimate::touch::{plan_touch, ProximityModel, TouchSetting};
/// let model = ProximityModel { half_extents: Vector3::new(0.03, 0.02, 0.015), tip_radius: 0.002,
///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
/// let setting = TouchSetting { model, keepouts: vec![], table_z: 0.0, reach: 0.05, clearance: 0.003, stand_out: 0.0 };
/// let belief = CorrelatedPose::new(Isometry3::translation(0.5, 0.0, 0.015), Matrix6::identity() * 1e-6).unwrap();
/// let plan = plan_touch(&belief, &setting, &[]).unwrap();
/// assert_ne!(plan.face, 5, "never the face on the table");
/// ```
pub fn plan_touch(
    belief: &CorrelatedPose,
    setting: &TouchSetting,
    done: &[TouchPlan],
) -> Option<TouchPlan> {
    plan_judged(belief, belief.cov(), setting, done)
}

/// [`plan_touch`] with the information judged on its own covariance.
fn plan_judged(
    belief: &CorrelatedPose,
    judge: &Matrix6<f64>,
    setting: &TouchSetting,
    done: &[TouchPlan],
) -> Option<TouchPlan> {
    let model = &setting.model;
    let mean = belief.mean();
    let cov = belief.cov();
    let h = model.half_extents;
    let r = model.tip_radius;
    let top = highest_corner(mean, &h) + setting.stand_out;
    let mut best: Option<TouchPlan> = None;
    let mut best_expected = f64::NEG_INFINITY;
    const GRID: usize = 7;
    for f in 0..6 {
        let (axis, sign) = face_axis(f);
        let n_base = mean.rotation * face_normal(f);
        if n_base.z < -0.5 {
            continue;
        }
        let (j, k) = ((axis + 1) % 3, (axis + 2) % 3);
        for a in 0..GRID {
            for b in 0..GRID {
                let frac = |i: usize| -0.9 + 1.8 * i as f64 / (GRID - 1) as f64;
                let mut p = Vector3::zeros();
                p[axis] = sign * h[axis];
                p[j] = frac(a) * h[j];
                p[k] = frac(b) * h[k];
                let point = Point3::from(p);
                let (row, n) = plane_jacobian(mean, f, &point);
                // The 3σ displacement of the landing point, in the base.
                let a_vec = mean.rotation * point.coords;
                let mut jp = nalgebra::Matrix3x6::zeros();
                jp.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&(-so3::hat(&a_vec)));
                jp.fixed_view_mut::<3, 3>(0, 3)
                    .copy_from(&nalgebra::Matrix3::identity());
                let point_cov = jp * cov * jp.transpose();
                let three_sigma = 3.0 * point_cov.symmetric_eigenvalues().amax().max(0.0).sqrt();
                // How far the landing point may stray along each of the
                // face's axes, and in its plane at worst.
                let sigma_along = |axis: usize| {
                    let mut e = Vector3::zeros();
                    e[axis] = 1.0;
                    let e = mean.rotation * e;
                    (e.transpose() * point_cov * e)[0].max(1e-18).sqrt()
                };
                let plane = nalgebra::Matrix3::identity() - n * n.transpose();
                let in_plane = (plane * point_cov * plane)
                    .symmetric_eigenvalues()
                    .amax()
                    .max(1e-18)
                    .sqrt();
                // Room to the face's edges and keep-outs, in σ, and the
                // chance that the tip lands on the face.
                let spare = r + 1e-3;
                let sj = (h[j] - p[j].abs() - spare) / sigma_along(j);
                let sk = (h[k] - p[k].abs() - spare) / sigma_along(k);
                let mut safety = sj.min(sk);
                let mut hit = (1.0 - 2.0 * upper_tail(sj)) * (1.0 - 2.0 * upper_tail(sk));
                let variance = (row.transpose() * cov * row)[0];
                let along = variance.max(0.0).sqrt() * 3.0 + setting.clearance;
                // The approach: straight down onto a face that looks up,
                // level onto one that looks sideways, along the believed
                // normal otherwise (and then its start lies this far
                // sideways of its end).
                let approach = approach_direction(&n);
                let lean = along * (1.0 - approach.dot(&n).powi(2)).max(0.0).sqrt();
                let mut blocked = false;
                for o in setting.keepouts.iter().filter(|o| o.face == f) {
                    let mut d = point.coords - o.centre.coords;
                    d[axis] = 0.0;
                    let room = d.norm() - o.radius - spare;
                    if o.solid {
                        blocked |= room - lean < 3.0 * in_plane;
                    } else {
                        let so = room / in_plane;
                        safety = safety.min(so);
                        hit *= 1.0 - upper_tail(so);
                    }
                }
                if blocked {
                    continue;
                }
                if safety < 1.0 {
                    continue;
                }
                let target = mean * point + n * r;
                // The table, and the hand above a side touch.
                if n.z < 0.5 {
                    if target.z - r - three_sigma - 2e-3 < setting.table_z {
                        continue;
                    }
                    if top + three_sigma + 2e-3 - target.z > setting.reach {
                        continue;
                    }
                }
                // Earlier touches on this face.
                if done.iter().any(|d| {
                    d.face == f && (d.point_in_part - point).norm() < 0.25 * h[j].min(h[k])
                }) {
                    continue;
                }
                // Judged with a reading σ of at least 0.5 mm, a direction
                // one touch has found still gains from a second, so extra
                // touches spread over the directions and make each one
                // checkable against another (a wrong contact stands out).
                let judged = model.sigma_position.max(PLANNING_SIGMA);
                let judged_variance = (row.transpose() * judge * row)[0];
                let information = 0.5 * (1.0 + judged_variance / (judged * judged)).ln();
                // The expected information: a miss tells little.
                let expected = information * hit.max(0.0);
                if best.is_none_or(|_| expected > best_expected + 1e-12) {
                    best_expected = expected;
                    best = Some(TouchPlan {
                        face: f,
                        point_in_part: point,
                        start: target - approach * (along / approach.dot(&-n).max(0.5)),
                        direction: Unit::new_normalize(approach),
                        travel: 2.0 * along / approach.dot(&-n).max(0.5),
                        information,
                    });
                }
            }
        }
    }
    best
}

/// The planning belief after a reading of `plan`: a Kalman step on the
/// point-on-plane residual of a contact (the belief unchanged by a miss,
/// or by a contact more than `gate` σ from where it was expected, which
/// the planner does not trust and the estimator judges). Returns the new
/// belief and the reading's innovation in σ.
///
/// ```
/// use nalgebra::{Isometry3, Matrix6, Point3, Vector3, Unit};
/// use sigmatask::belief::CorrelatedPose;
/// use sigmatask::estimate::touch::{plan_touch, update_plan_belief, ProximityModel, TouchReading, TouchSetting};
/// let model = ProximityModel { half_extents: Vector3::new(0.03, 0.02, 0.015), tip_radius: 0.002,
///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
/// let setting = TouchSetting { model, keepouts: vec![], table_z: 0.0, reach: 0.05, clearance: 0.003, stand_out: 0.0 };
/// let belief = CorrelatedPose::new(Isometry3::translation(0.5, 0.0, 0.015), Matrix6::identity() * 1e-6).unwrap();
/// let plan = plan_touch(&belief, &setting, &[]).unwrap();
/// // The face was exactly where it was believed to be.
/// let reading = TouchReading::Contact { centre: plan.start + plan.direction.into_inner() * plan.travel / 2.0,
///     normal: -plan.direction };
/// let (after, innovation) = update_plan_belief(&belief, &model, &plan, &reading, 4.0);
/// assert!(innovation.unwrap().abs() < 1e-9);
/// assert!(after.cov().determinant() < belief.cov().determinant());
/// ```
pub fn update_plan_belief(
    belief: &CorrelatedPose,
    model: &ProximityModel,
    plan: &TouchPlan,
    reading: &TouchReading,
    gate: f64,
) -> (CorrelatedPose, Option<f64>) {
    let Some((row, innovation, s)) = contact_residual(belief, model, plan, reading) else {
        return (belief.clone(), None);
    };
    let (mean, cov) = (belief.mean(), belief.cov());
    let in_sigmas = innovation / s.sqrt();
    if in_sigmas.abs() > gate {
        return (belief.clone(), Some(in_sigmas));
    }
    let gain = cov * row / s;
    let xi = gain * innovation;
    let new_cov = crate::belief::covariance::symmetrized(
        &((Matrix6::identity() - gain * row.transpose()) * cov),
    );
    let new_mean = perturbed(mean, &xi);
    match CorrelatedPose::new(new_mean, new_cov) {
        Ok(updated) => (updated, Some(in_sigmas)),
        Err(_) => (belief.clone(), Some(in_sigmas)),
    }
}

/// A contact's point-on-plane residual on `plan`'s face: the Jacobian row,
/// the innovation (m) and its variance; `None` for a miss.
fn contact_residual(
    belief: &CorrelatedPose,
    model: &ProximityModel,
    plan: &TouchPlan,
    reading: &TouchReading,
) -> Option<(Vector6<f64>, f64, f64)> {
    let TouchReading::Contact { centre, .. } = reading else {
        return None;
    };
    let mean = belief.mean();
    let (row, n) = plane_jacobian(mean, plan.face, &plan.point_in_part);
    let face_point = mean * plan.point_in_part;
    let innovation = n.dot(&(centre - face_point)) - model.tip_radius;
    let s = (row.transpose() * belief.cov() * row)[0]
        + model.sigma_position * model.sigma_position
        + GATE_FLOOR * GATE_FLOOR;
    Some((row, innovation, s))
}

/// How far, in σ, a contact landed from where the planning belief
/// expected it on `plan`'s face (`None` for a miss): the innovation of
/// [`update_plan_belief`] without the update.
///
/// ```
/// use nalgebra::{Isometry3, Matrix6, Vector3};
/// use sigmatask::belief::CorrelatedPose;
/// use sigmatask::estimate::touch::{innovation, plan_touch, ProximityModel, TouchReading, TouchSetting};
/// let model = ProximityModel { half_extents: Vector3::new(0.03, 0.02, 0.015), tip_radius: 0.002,
///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
/// let setting = TouchSetting { model, keepouts: vec![], table_z: 0.0, reach: 0.05, clearance: 0.003, stand_out: 0.0 };
/// let belief = CorrelatedPose::new(Isometry3::translation(0.5, 0.0, 0.015), Matrix6::identity() * 1e-8).unwrap();
/// let plan = plan_touch(&belief, &setting, &[]).unwrap();
/// // The face was met 1 mm early along the approach: some 6σ.
/// let centre = plan.start + plan.direction.into_inner() * (plan.travel / 2.0 - 1e-3);
/// let reading = TouchReading::Contact { centre, normal: -plan.direction };
/// assert!(innovation(&belief, &model, &plan, &reading).unwrap().abs() > 4.0);
/// ```
pub fn innovation(
    belief: &CorrelatedPose,
    model: &ProximityModel,
    plan: &TouchPlan,
    reading: &TouchReading,
) -> Option<f64> {
    contact_residual(belief, model, plan, reading).map(|(_, innovation, s)| innovation / s.sqrt())
}

/// The covariance the planner judges information with, after a contact
/// on `plan`'s line: a Kalman step with the reading's σ taken as at least
/// 0.5 mm, so that a direction one touch has found still gains from a
/// second and extra touches spread over the directions (each then
/// checkable against another: a wrong contact stands out).
fn judged_update(
    judge: &Matrix6<f64>,
    mean: &Isometry3<f64>,
    model: &ProximityModel,
    plan: &TouchPlan,
) -> Matrix6<f64> {
    let (row, _) = plane_jacobian(mean, plan.face, &plan.point_in_part);
    let judged = model.sigma_position.max(PLANNING_SIGMA);
    let s = (row.transpose() * judge * row)[0] + judged * judged;
    let gain = judge * row / s;
    crate::belief::covariance::symmetrized(
        &((Matrix6::identity() - gain * row.transpose()) * judge),
    )
}

/// The sequence of touches of one localization: plans each touch from
/// what the earlier ones showed (the readings so far solved together with
/// the prior), and when a contact lands more than 4σ from where the
/// planning belief expected it, touches the same line again, so that a
/// wrong contact is outvoted by two that agree; a miss earns one more
/// touch elsewhere. At most two such extra touches per session.
#[derive(Debug, Clone)]
pub struct TouchSession {
    setting: TouchSetting,
    prior: CorrelatedPose,
    belief: CorrelatedPose,
    judge: Matrix6<f64>,
    wanted: usize,
    extra: usize,
    gate: f64,
    repeat: Option<TouchPlan>,
    plans: Vec<TouchPlan>,
    readings: Vec<TouchReading>,
    innovations: Vec<Option<f64>>,
}

impl TouchSession {
    /// A session of `touches` touches from `prior`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix6, Vector3};
    /// use sigmatask::belief::CorrelatedPose;
    /// use sigmatask::estimate::touch::{ProximityModel, TouchSession, TouchSetting};
    /// let model = ProximityModel { half_extents: Vector3::new(0.03, 0.02, 0.015), tip_radius: 0.002,
    ///     sigma_position: 1e-4, sigma_normal: 0.1, outlier_distance: 4.0 };
    /// let setting = TouchSetting { model, keepouts: vec![], table_z: 0.0, reach: 0.05, clearance: 0.003, stand_out: 0.0 };
    /// let prior = CorrelatedPose::new(Isometry3::translation(0.5, 0.0, 0.015), Matrix6::identity() * 1e-6).unwrap();
    /// let mut session = TouchSession::new(prior, setting, 6);
    /// assert!(session.next_plan().is_some());
    /// ```
    pub fn new(prior: CorrelatedPose, setting: TouchSetting, touches: usize) -> TouchSession {
        TouchSession {
            setting,
            judge: *prior.cov(),
            belief: prior.clone(),
            prior,
            wanted: touches,
            extra: 2,
            gate: 4.0,
            repeat: None,
            plans: Vec::new(),
            readings: Vec::new(),
            innovations: Vec::new(),
        }
    }

    /// The next touch, or `None` when the session is done (or no safe
    /// touch is left).
    pub fn next_plan(&mut self) -> Option<TouchPlan> {
        if let Some(plan) = self.repeat.take() {
            return Some(plan);
        }
        if self.plans.len() >= self.wanted {
            return None;
        }
        plan_judged(&self.belief, &self.judge, &self.setting, &self.plans)
    }

    /// Records what a planned touch read.
    pub fn record(&mut self, plan: TouchPlan, reading: TouchReading) {
        let innovation = innovation(&self.belief, &self.setting.model, &plan, &reading);
        let repeated = self.plans.last() == Some(&plan);
        let gated = innovation.is_some_and(|i| i.abs() > self.gate);
        // A miss the belief did not expect is checked the same way.
        let missed = matches!(reading, TouchReading::Miss { .. });
        if (gated || missed) && self.extra > 0 && !repeated {
            self.extra -= 1;
            self.wanted += 1;
            if gated {
                self.repeat = Some(plan);
            }
        }
        if innovation.is_some() && !gated {
            self.judge = judged_update(&self.judge, self.belief.mean(), &self.setting.model, &plan);
        }
        self.plans.push(plan);
        self.readings.push(reading);
        self.innovations.push(innovation);
        // The planning belief: the readings so far solved together with
        // the prior (Gauss–Newton, robust), not a chain of linear updates,
        // which a 5° prior and a 10 µm reading make overconfident.
        let white = Whitening::new(&self.prior);
        // Each contact on the face it was planned for (a planning belief
        // with few readings must not explain one by turning the part until
        // another face is nearer); contacts the gate turned away do not
        // count. (Weighing them robustly instead, as the final estimate
        // does, was tried: with one reading per direction nothing outvotes
        // anything, and over 200 sim seeds it lost the top face's touch in
        // one run of six.)
        let faces: Vec<usize> = self.plans.iter().map(|p| p.face).collect();
        let weights: Vec<f64> = self
            .innovations
            .iter()
            .map(|i| {
                if i.is_some_and(|i| i.abs() > self.gate) {
                    0.0
                } else {
                    1.0
                }
            })
            .collect();
        let (mean, hessian) = polish(
            &white,
            &self.setting.model,
            &self.readings,
            *self.belief.mean(),
            (Some(&weights), Some(&faces)),
            1.0,
        );
        if let Some(cov) = hessian.try_inverse() {
            if let Ok(belief) =
                CorrelatedPose::new(mean, crate::belief::covariance::symmetrized(&cov))
            {
                self.belief = belief;
            }
        }
    }

    /// The planning belief: the readings so far with the prior.
    pub fn belief(&self) -> &CorrelatedPose {
        &self.belief
    }

    /// The touches so far.
    pub fn plans(&self) -> &[TouchPlan] {
        &self.plans
    }

    /// What they read.
    pub fn readings(&self) -> &[TouchReading] {
        &self.readings
    }

    /// Each contact's distance from where it was expected (σ of the
    /// planning belief); `None` for a miss.
    pub fn innovations(&self) -> &[Option<f64>] {
        &self.innovations
    }
}
