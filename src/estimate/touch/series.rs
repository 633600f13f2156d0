//! The Scaling Series in the prior's whitened tangent space, then the
//! Gauss–Newton polish and importance sampling of the posterior.

use super::*;
use crate::belief::left_perturbation;
use crate::belief::{BeliefError, CorrelatedPose, Particles, left_perturbed};
use nalgebra::{DMatrix, DVector, Isometry3, Matrix6, Vector3, Vector6};
use rand::{Rng, RngExt};
use rayon::prelude::*;
use serde::Serialize;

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
    /// The face it touched (an index into the shape's faces:
    /// [`FACE_NAMES`] for a box); `None` for a miss.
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
pub(super) struct Whitening {
    mean: Isometry3<f64>,
    l: Matrix6<f64>,
    l_inv: Matrix6<f64>,
}

impl Whitening {
    pub(super) fn new(prior: &CorrelatedPose) -> Whitening {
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

    pub(super) fn pose(&self, z: &Vector6<f64>) -> Isometry3<f64> {
        let xi = self.l * z;
        perturbed(&self.mean, &xi)
    }

    /// The prior's `−½ zᵀz` at a pose.
    pub(super) fn log_prior(&self, pose: &Isometry3<f64>) -> f64 {
        let z = self.l_inv * tangent(&self.mean, pose);
        -0.5 * z.norm_squared()
    }
}

pub(super) fn perturbed(pose: &Isometry3<f64>, xi: &Vector6<f64>) -> Isometry3<f64> {
    left_perturbed(
        pose,
        &Vector3::new(xi[0], xi[1], xi[2]),
        &Vector3::new(xi[3], xi[4], xi[5]),
    )
}

/// The left perturbation `[δR; δt]` that takes `from` to `to`, stacked.
pub(super) fn tangent(from: &Isometry3<f64>, to: &Isometry3<f64>) -> Vector6<f64> {
    let (r, t) = left_perturbation(from, to);
    Vector6::new(r.x, r.y, r.z, t.x, t.y, t.z)
}

/// A uniform draw from the 6-ball of radius `radius`.
pub(super) fn in_ball<R: Rng + ?Sized>(radius: f64, rng: &mut R) -> Vector6<f64> {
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
/// use sigmatask::estimate::touch::{localize, ProximityModel, ScalingSeries, TouchReading, TouchShape};
/// let model = ProximityModel { shape: TouchShape::Box(Vector3::new(0.03, 0.02, 0.015)), tip_radius: 0.002,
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
/// use sigmatask::estimate::touch::{localize_from, ProximityModel, ScalingSeries, TouchReading, TouchShape};
/// let model = ProximityModel { shape: TouchShape::Box(Vector3::new(0.03, 0.02, 0.015)), tip_radius: 0.002,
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
    validate(readings, model)?;
    let white = Whitening::new(prior);
    let problem = Problem {
        white: &white,
        model,
        readings,
    };
    let series = anneal(&problem, prior, config, rng);
    // The series leaves the mode to about its precision: the polish starts
    // with readings counted inliers to a few times that.
    let polish_tau =
        (3.0 * config.precision_m.max(model.sigma_position) / model.sigma_position).powi(2);
    let (map, cov, series_mode) = mode(&problem, prior, &series, starts, polish_tau);
    let rival_nats = rival(&problem, &series, &map, &cov, polish_tau);
    let particles = importance(&problem, &map, &cov, config.posterior_particles, rng)?;
    let effective_sample_size = particles.effective_sample_size();
    let gaussian = weighted_gaussian(&particles, &map)?;
    Ok(TouchEstimate {
        readings: reading_fits(model, gaussian.mean(), readings),
        evaluations: series.evaluations + particles.len(),
        particles,
        gaussian,
        stages: series.stages,
        effective_sample_size,
        rival_nats,
        series_mode,
    })
}

/// Finite readings and a model of positive, finite sizes and noises.
fn validate(readings: &[TouchReading], model: &ProximityModel) -> Result<(), TouchError> {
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
            TouchReading::AtStart { centre } => centre.coords.iter().all(|v| v.is_finite()),
        };
        if !finite {
            return Err(TouchError::NotFinite(i));
        }
    }
    let good = |v: f64| v.is_finite() && v > 0.0;
    if !(model.shape.is_valid()
        && good(model.tip_radius)
        && good(model.sigma_position)
        && good(model.sigma_normal)
        && good(model.outlier_distance))
    {
        return Err(TouchError::BadModel);
    }
    Ok(())
}

/// What the likelihood is evaluated on: the prior's whitening, the model
/// and the readings.
struct Problem<'a> {
    white: &'a Whitening,
    model: &'a ProximityModel,
    readings: &'a [TouchReading],
}

impl Problem<'_> {
    /// The log posterior of a pose.
    fn log_posterior(&self, pose: &Isometry3<f64>) -> f64 {
        self.white.log_prior(pose) + self.model.log_likelihood(pose, self.readings, 1.0)
    }

    /// Gauss–Newton on the robust objective from `start`: the optimum and
    /// its Hessian.
    fn polish(&self, start: Isometry3<f64>, tau: f64) -> (Isometry3<f64>, Matrix6<f64>) {
        polish(
            self.white,
            self.model,
            self.readings,
            start,
            (None, None),
            tau,
        )
    }
}

/// The last stage of the Scaling Series: its samples (whitened) and their
/// log weights, with the stages and likelihood evaluations it took.
struct Annealed {
    samples: Vec<Vector6<f64>>,
    log_w: Vec<f64>,
    stages: usize,
    evaluations: usize,
}

/// The Scaling Series from a ball of `region_sigmas` down to the scale at
/// which the probe's noise is resolved, each stage's likelihood tempered to
/// its neighbourhood's radius, the last untempered and with the prior.
fn anneal<R: Rng + ?Sized>(
    problem: &Problem<'_>,
    prior: &CorrelatedPose,
    config: &ScalingSeries,
    rng: &mut R,
) -> Annealed {
    let (white, model, readings) = (problem.white, problem.model, problem.readings);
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
    Annealed {
        samples: last.0,
        log_w: last.1,
        stages,
        evaluations,
    }
}

/// The mode: the series' best sample polished, against the other `starts`
/// polished; the series' own unless another is clearly better (by more
/// than a nat). Its Laplace covariance (the prior's when the Hessian is
/// singular), and whether the series' own mode won.
fn mode(
    problem: &Problem<'_>,
    prior: &CorrelatedPose,
    series: &Annealed,
    starts: &[Isometry3<f64>],
    polish_tau: f64,
) -> (Isometry3<f64>, Matrix6<f64>, bool) {
    let white = problem.white;
    let best = series
        .samples
        .iter()
        .zip(&series.log_w)
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(z, _)| white.pose(z))
        .unwrap_or(white.mean);
    let polished: Vec<(Isometry3<f64>, Matrix6<f64>)> = std::iter::once(best)
        .chain(starts.iter().copied())
        .map(|start| problem.polish(start, polish_tau))
        .collect();
    let scores: Vec<f64> = polished
        .iter()
        .map(|(p, _)| problem.log_posterior(p))
        .collect();
    let winner = (0..polished.len())
        .max_by(|&a, &b| scores[a].total_cmp(&scores[b]))
        .unwrap_or(0);
    let winner = if scores[winner] > scores[0] + 1.0 {
        winner
    } else {
        0
    };
    let (map, hessian) = polished[winner];
    let cov = hessian
        .try_inverse()
        .map(|c| crate::belief::covariance::symmetrized(&c))
        .unwrap_or_else(|| *prior.cov());
    (map, cov, winner == 0)
}

/// Another explanation: the series' best samples, polished each; a result
/// more than 5σ (of the posterior) from the mode that is nearly as likely
/// is a rival pose the touches cannot rule out. How much less likely the
/// best rival is (nats), when there is one.
fn rival(
    problem: &Problem<'_>,
    series: &Annealed,
    map: &Isometry3<f64>,
    cov: &Matrix6<f64>,
    polish_tau: f64,
) -> Option<f64> {
    let inv = cov.try_inverse().unwrap_or_else(Matrix6::zeros);
    let mut order: Vec<usize> = (0..series.samples.len()).collect();
    order.sort_by(|&a, &b| series.log_w[b].total_cmp(&series.log_w[a]));
    let best_score = problem.log_posterior(map);
    order
        .iter()
        .take(RIVAL_CANDIDATES)
        .map(|&i| {
            problem
                .polish(problem.white.pose(&series.samples[i]), polish_tau)
                .0
        })
        .filter(|pose| {
            let d = tangent(map, pose);
            (d.transpose() * inv * d)[0] > 25.0
        })
        .map(|pose| best_score - problem.log_posterior(&pose))
        .fold(None, |acc: Option<f64>, gap| {
            Some(acc.map_or(gap, |a| a.min(gap)))
        })
}

/// `n` weighted samples of the posterior: drawn from the Laplace
/// approximation at the mode inflated 1.5×, weighted by the true posterior
/// over the proposal.
fn importance<R: Rng + ?Sized>(
    problem: &Problem<'_>,
    map: &Isometry3<f64>,
    cov: &Matrix6<f64>,
    n: usize,
    rng: &mut R,
) -> Result<Particles, BeliefError> {
    let inflation = 1.5f64;
    let proposal = crate::belief::covariance::sqrt_psd(&(cov * inflation * inflation));
    let proposal_inv = (cov * inflation * inflation)
        .try_inverse()
        .unwrap_or_else(Matrix6::zeros);
    let draws: Vec<Vector6<f64>> = (0..n.max(1))
        .map(|_| proposal * crate::belief::normal_vector6(rng))
        .collect();
    let poses: Vec<Isometry3<f64>> = draws.iter().map(|xi| perturbed(map, xi)).collect();
    let log_weights: Vec<f64> = poses
        .par_iter()
        .zip(draws.par_iter())
        .map(|(pose, xi)| {
            problem.log_posterior(pose) + 0.5 * (xi.transpose() * proposal_inv * xi)[0]
        })
        .collect();
    Particles::from_log_weights(poses, log_weights)
}

/// Each reading's distance from the estimate, in σ, and whether it is an
/// outlier (beyond the model's outlier distance).
fn reading_fits(
    model: &ProximityModel,
    estimate: &Isometry3<f64>,
    readings: &[TouchReading],
) -> Vec<ReadingFit> {
    let cap = model.outlier_distance;
    readings
        .iter()
        .map(|reading| match reading {
            TouchReading::Contact { centre, normal } => {
                let (face, d2) = model.contact_distance2(estimate, centre, normal);
                ReadingFit {
                    face: Some(face),
                    distance_sigmas: d2.sqrt(),
                    outlier: d2.sqrt() > cap,
                }
            }
            TouchReading::Miss { .. } | TouchReading::AtStart { .. } => {
                let d = model.reading_distance2(estimate, reading).sqrt();
                ReadingFit {
                    face: None,
                    distance_sigmas: d,
                    outlier: d > cap,
                }
            }
        })
        .collect()
}

/// An even-density cover of the union of the balls of `radius` around
/// `centres`: `per` draws in each ball, a draw dropped when it falls in the
/// ball of an earlier centre (already covered) or outside the region.
pub(super) fn cover<R: Rng + ?Sized>(
    centres: &[Vector6<f64>],
    radius: f64,
    per: usize,
    region: f64,
    rng: &mut R,
) -> Vec<Vector6<f64>> {
    let r2 = radius * radius;
    // Only an earlier centre within 2·radius of this one can hold a draw
    // of its ball: those are found once per centre, not once per draw.
    let near: Vec<Vec<usize>> = (0..centres.len())
        .map(|i| {
            (0..i)
                .filter(|&j| (centres[i] - centres[j]).norm_squared() < 4.0 * r2)
                .collect()
        })
        .collect();
    let mut out = Vec::with_capacity(centres.len() * per);
    for (centre, earlier) in centres.iter().zip(&near) {
        for _ in 0..per {
            let z = centre + in_ball(radius, rng);
            if z.norm() > region {
                continue;
            }
            if earlier
                .iter()
                .any(|&j| (z - centres[j]).norm_squared() < r2)
            {
                continue;
            }
            out.push(z);
        }
    }
    out
}

/// Survivors of a stage: a systematic resample of the samples by their
/// weights (at most `cap` draws), duplicates dropped.
pub(super) fn prune<R: Rng + ?Sized>(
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
pub(super) fn polish(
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
pub(super) fn weighted_gaussian(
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
