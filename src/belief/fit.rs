//! Gaussian ↔ particles: sampling a Gaussian, and fitting particles back
//! with the weighted Karcher mean, with a test for multimodality (a 1–3
//! component mixture fitted by EM in the tangent space at the mean, chosen
//! by BIC) and a report of what the fit could not represent.

use super::covariance::sqrt_psd;
use super::particles::normal_vector;
use super::planar::PlanarParticles;
use super::so3::{exp, log};
use super::{BeliefError, Particles, PoseGaussian};
use nalgebra::{
    Isometry3, Matrix3, Matrix6, Quaternion, Translation3, UnitQuaternion, Vector3, Vector6,
};
use rand::Rng;
use serde::Serialize;

impl PoseGaussian {
    /// `n` equally weighted particles drawn from the belief:
    /// `ξ = L z`, `L Lᵀ = Σ`, `R = exp([ξ_R]x) R̄`, `t = t̄ + ξ_t`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3};
    /// use rand::SeedableRng;
    /// use sigmatask::belief::PoseGaussian;
    /// let belief = PoseGaussian::new(Isometry3::identity(), Matrix3::identity() * 1e-4, Matrix3::identity() * 1e-6).unwrap();
    /// let particles = belief.sample(500, &mut rand::rngs::StdRng::seed_from_u64(7));
    /// assert_eq!(particles.len(), 500);
    /// ```
    pub fn sample<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Particles {
        let (l_rot, l_trans) = (sqrt_psd(self.cov_rot()), sqrt_psd(self.cov_trans()));
        let poses = (0..n)
            .map(|_| {
                let rot = l_rot * normal_vector(rng);
                let trans = l_trans * normal_vector(rng);
                self.perturbed(&rot, &trans)
            })
            .collect();
        Particles::uniform(poses)
    }

    /// `n` particles of the belief's table-plane marginal ([`PoseGaussian::planar`]),
    /// at the mean's height and tilt.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3, Vector3};
    /// use rand::SeedableRng;
    /// use sigmatask::belief::PoseGaussian;
    /// let mean = Isometry3::new(Vector3::new(0.0, 0.0, 0.055), Vector3::z() * 0.3);
    /// let belief = PoseGaussian::new(mean, Matrix3::identity() * 1e-4, Matrix3::identity() * 1e-6).unwrap();
    /// let particles = belief.sample_planar(100, &mut rand::rngs::StdRng::seed_from_u64(7));
    /// assert!((particles.pose(0).translation.z - 0.055).abs() < 1e-15);
    /// ```
    pub fn sample_planar<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> PlanarParticles {
        let planar = self.planar();
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), planar.mean().z);
        let tilt = yaw.inverse() * self.mean_rotation();
        planar.sample(n, self.mean().translation.z, tilt, rng)
    }
}

/// Options of [`Particles::fit`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitConfig {
    /// The most mixture components tried (1 to 3). Default 3.
    pub max_components: usize,
    /// EM runs on at most this many points, drawn from the particles by a
    /// deterministic systematic resampling. Default 1000: enough to resolve
    /// modes holding a few per cent of the mass.
    pub em_points: usize,
    /// A mixture is chosen only when its BIC beats the single Gaussian's by
    /// more than this. Default 10 ("very strong" evidence, Kass & Raftery).
    pub bic_margin: f64,
    /// The most EM iterations per initialisation. Default 50.
    pub max_em_iterations: usize,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            max_components: 3,
            em_points: 1000,
            bic_margin: 10.0,
            max_em_iterations: 50,
        }
    }
}

/// One component of a mixture.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MixtureComponent {
    /// Its share of the probability mass.
    pub weight: f64,
    /// Its Gaussian.
    pub gaussian: PoseGaussian,
}

/// What the particles were fitted with.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Fitted {
    /// One Gaussian represents them.
    Gaussian(PoseGaussian),
    /// They are multimodal: 2 or 3 components, heaviest first.
    Mixture(Vec<MixtureComponent>),
}

/// What the fit did and found, for the executor's trace.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitDiagnostics {
    /// Karcher-mean iterations.
    pub karcher_iterations: usize,
    /// The norm of the last Karcher step (rad).
    pub karcher_residual: f64,
    /// The largest geodesic distance of a weighted particle's rotation from
    /// the mean (rad).
    pub max_geodesic_distance: f64,
    /// True when some rotation lies beyond π/2 from the mean: the Karcher
    /// mean need not be unique and one Gaussian does not represent the set.
    pub spread_beyond_half_pi: bool,
    /// The BIC of 1, 2, … components (lower is better).
    pub bic: Vec<f64>,
    /// The number of components chosen.
    pub components: usize,
    /// The log-likelihood of the chosen mixture minus that of one Gaussian.
    pub log_likelihood_gain: f64,
    /// EM iterations spent, over every component count.
    pub em_iterations: usize,
    /// The effective sample size of the particles.
    pub effective_sample_size: f64,
}

/// The result of [`Particles::fit`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitReport {
    /// One Gaussian, or a mixture when the particles are multimodal.
    pub fitted: Fitted,
    /// The one-Gaussian fit, always (the moment match of the whole set).
    pub single: PoseGaussian,
    /// How the fit went.
    pub diagnostics: FitDiagnostics,
}

impl FitReport {
    /// True when the particles were found multimodal or too spread for one
    /// Gaussian.
    pub fn is_multimodal(&self) -> bool {
        matches!(self.fitted, Fitted::Mixture(_)) || self.diagnostics.spread_beyond_half_pi
    }
}

/// The weighted Karcher mean of the particles' rotations and the weighted
/// mean of their translations.
pub(crate) fn karcher_mean(particles: &Particles) -> Isometry3<f64> {
    karcher(particles.poses(), &particles.weights().normalized()).0
}

/// The weighted Karcher mean with its iteration count and last step.
fn karcher(poses: &[Isometry3<f64>], weights: &[f64]) -> (Isometry3<f64>, usize, f64) {
    let heaviest = weights
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i);
    let reference = poses[heaviest].rotation;
    // Start from the chordal mean of sign-aligned quaternions: close to the
    // Karcher mean for a concentrated set, so one or two steps suffice.
    let mut sum = Quaternion::new(0.0, 0.0, 0.0, 0.0);
    let mut translation = Vector3::zeros();
    for (pose, w) in poses.iter().zip(weights) {
        let q = pose.rotation.quaternion();
        let sign = if q.dot(reference.quaternion()) < 0.0 {
            -1.0
        } else {
            1.0
        };
        sum += q * (sign * w);
        translation += pose.translation.vector * *w;
    }
    let mut mean = if sum.norm() > 1e-6 {
        UnitQuaternion::from_quaternion(sum)
    } else {
        reference
    };
    let (mut iterations, mut residual) = (0, f64::INFINITY);
    while iterations < 50 {
        let mut step = Vector3::zeros();
        for (pose, w) in poses.iter().zip(weights) {
            step += log(&(pose.rotation * mean.inverse())) * *w;
        }
        mean = exp(&step) * mean;
        iterations += 1;
        residual = step.norm();
        if residual < 1e-10 {
            break;
        }
    }
    (
        Isometry3::from_parts(Translation3::from(translation), mean),
        iterations,
        residual,
    )
}

/// The moment-matched Gaussian of weighted poses about `mean`.
fn moments(poses: &[Isometry3<f64>], weights: &[f64], mean: &Isometry3<f64>) -> PoseGaussian {
    let (mut cov_rot, mut cov_trans) = (Matrix3::zeros(), Matrix3::zeros());
    let mut sum_sq = 0.0;
    let mut total = 0.0;
    for (pose, w) in poses.iter().zip(weights) {
        let (r, t) = super::left_perturbation(mean, pose);
        cov_rot += r * r.transpose() * *w;
        cov_trans += t * t.transpose() * *w;
        sum_sq += w * w;
        total += w;
    }
    // Weights may be responsibilities that do not sum to one.
    let (cov_rot, cov_trans, sum_sq) = if total > 0.0 {
        (cov_rot / total, cov_trans / total, sum_sq / (total * total))
    } else {
        (cov_rot, cov_trans, sum_sq)
    };
    let correction = 1.0 - sum_sq;
    let (cov_rot, cov_trans) = if correction > 1e-12 {
        (cov_rot / correction, cov_trans / correction)
    } else {
        (Matrix3::zeros(), Matrix3::zeros())
    };
    PoseGaussian::from_parts(*mean, cov_rot, cov_trans)
}

impl Particles {
    /// The one-Gaussian fit: weighted Karcher mean (from the chordal mean,
    /// `ξᵢ = log(Rᵢ R̄ᵀ)`, `R̄ ← exp(Σ wᵢ ξᵢ) R̄` until the step is below
    /// 1e-10 rad) and `Σ = Σ wᵢ ξᵢ ξᵢᵀ / (1 − Σ wᵢ²)`.
    ///
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::{Isometry3, Matrix3, Vector3};
    /// use rand::SeedableRng;
    /// use sigmatask::belief::PoseGaussian;
    /// let mean = Isometry3::new(Vector3::new(0.1, 0.0, 0.0), Vector3::new(0.0, 1.0, 0.0));
    /// let belief = PoseGaussian::new(mean, Matrix3::identity() * 1e-3, Matrix3::identity() * 1e-6).unwrap();
    /// let fitted = belief.sample(20_000, &mut rand::rngs::StdRng::seed_from_u64(1)).fit_gaussian().unwrap();
    /// assert_relative_eq!(fitted.cov_rot()[(0, 0)], 1e-3, max_relative = 0.05);
    /// ```
    pub fn fit_gaussian(&self) -> Result<PoseGaussian, BeliefError> {
        if self.is_empty() {
            return Err(BeliefError::Empty { what: "particles" });
        }
        let w = self.weights().normalized();
        let (mean, _, _) = karcher(self.poses(), &w);
        Ok(moments(self.poses(), &w, &mean))
    }

    /// The full fit: one Gaussian, and a test of whether the particles are
    /// multimodal (EM on 1 to `max_components` components in the tangent
    /// space at the mean, standardised per coordinate, coordinates without
    /// spread left out; chosen by BIC with a margin). Multimodal particles
    /// come back as a mixture whose components are Karcher fits weighted by
    /// their responsibilities.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3, Vector3};
    /// use rand::SeedableRng;
    /// use sigmatask::belief::{FitConfig, Fitted, PoseGaussian, Particles};
    /// let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    /// let cov = (Matrix3::identity() * 1e-4, Matrix3::identity() * 1e-6);
    /// // Two face alignments of a box, 90° apart.
    /// let a = PoseGaussian::new(Isometry3::identity(), cov.0, cov.1).unwrap();
    /// let b = PoseGaussian::new(Isometry3::rotation(Vector3::z() * std::f64::consts::FRAC_PI_2), cov.0, cov.1).unwrap();
    /// let mut poses = a.sample(1000, &mut rng).poses().to_vec();
    /// poses.extend_from_slice(b.sample(1000, &mut rng).poses());
    /// let report = Particles::uniform(poses).fit(&FitConfig::default()).unwrap();
    /// assert!(matches!(report.fitted, Fitted::Mixture(ref c) if c.len() == 2));
    /// ```
    pub fn fit(&self, config: &FitConfig) -> Result<FitReport, BeliefError> {
        if self.is_empty() {
            return Err(BeliefError::Empty { what: "particles" });
        }
        let w = self.weights().normalized();
        let (mean, karcher_iterations, karcher_residual) = karcher(self.poses(), &w);
        let single = moments(self.poses(), &w, &mean);
        let max_geodesic_distance = self
            .poses()
            .iter()
            .zip(&w)
            .filter(|(_, wi)| **wi > 0.0)
            .map(|(p, _)| super::left_perturbation(&mean, p).0.norm())
            .fold(0.0, f64::max);
        let mut diagnostics = FitDiagnostics {
            karcher_iterations,
            karcher_residual,
            max_geodesic_distance,
            spread_beyond_half_pi: max_geodesic_distance > std::f64::consts::FRAC_PI_2,
            bic: Vec::new(),
            components: 1,
            log_likelihood_gain: 0.0,
            em_iterations: 0,
            effective_sample_size: self.effective_sample_size(),
        };
        let mut fitted = Fitted::Gaussian(single.clone());
        if config.max_components >= 2
            && let Some(model) = choose_mixture(self, &mean, config, &mut diagnostics)
        {
            fitted = model;
        }
        Ok(FitReport {
            fitted,
            single,
            diagnostics,
        })
    }
}

/// Tangent coordinates `[ξ_R; ξ_t]` of every particle at `mean`.
fn tangent_points(poses: &[Isometry3<f64>], mean: &Isometry3<f64>) -> Vec<Vector6<f64>> {
    poses
        .iter()
        .map(|p| {
            let (r, t) = super::left_perturbation(mean, p);
            Vector6::new(r.x, r.y, r.z, t.x, t.y, t.z)
        })
        .collect()
}

/// The most components a mixture may have.
const MAX_COMPONENTS: usize = 3;

/// A Gaussian mixture on standardised tangent coordinates. Coordinates
/// without spread are zero in every point and keep the ridge variance in
/// every component: they add the same constant to every component count's
/// log-likelihood and so do not bias the choice.
struct Mixture {
    k: usize,
    weights: [f64; MAX_COMPONENTS],
    means: [Vector6<f64>; MAX_COMPONENTS],
    covs: [Matrix6<f64>; MAX_COMPONENTS],
}

/// Per component: `log πc − ½ log det Σc − 3 log 2π` and `L⁻¹` of `Σc = L Lᵀ`.
fn component_factors(mixture: &Mixture) -> Option<Vec<(f64, Matrix6<f64>)>> {
    (0..mixture.k)
        .map(|c| {
            let cholesky = mixture.covs[c].cholesky()?;
            let l = cholesky.l();
            let log_det: f64 = 2.0 * l.diagonal().iter().map(|x| x.ln()).sum::<f64>();
            let inverse = l.try_inverse()?;
            let constant = mixture.weights[c].max(1e-300).ln()
                - 0.5 * (log_det + 6.0 * (2.0 * std::f64::consts::PI).ln());
            Some((constant, inverse))
        })
        .collect()
}

/// `log πc + log N(x; μc, Σc)` for each component at one point.
fn log_densities(
    mixture: &Mixture,
    factors: &[(f64, Matrix6<f64>)],
    x: &Vector6<f64>,
) -> [f64; MAX_COMPONENTS] {
    let mut out = [f64::NEG_INFINITY; MAX_COMPONENTS];
    for (c, (constant, inverse)) in factors.iter().enumerate() {
        let z = inverse * (x - mixture.means[c]);
        out[c] = constant - 0.5 * z.norm_squared();
    }
    out
}

fn log_sum_exp(values: &[f64]) -> f64 {
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return max;
    }
    max + values.iter().map(|v| (v - max).exp()).sum::<f64>().ln()
}

/// Starting assignments for EM with `k` components, from two deterministic
/// initialisations: quantiles along the coordinate of least kurtosis (a
/// mixture of separated modes is platykurtic along the axis that separates
/// them), and farthest points refined by k-means.
fn initial_assignments(points: &[Vector6<f64>], active: &[usize], k: usize) -> Vec<Vec<usize>> {
    let n = points.len();
    let mut candidates = Vec::new();
    let kurtosis = |j: usize| points.iter().map(|x| x[j].powi(4)).sum::<f64>() / n as f64;
    if let Some(&axis) = active
        .iter()
        .min_by(|&&a, &&b| kurtosis(a).total_cmp(&kurtosis(b)))
    {
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| points[a][axis].total_cmp(&points[b][axis]));
        let mut assignment = vec![0usize; n];
        for (rank, &i) in order.iter().enumerate() {
            assignment[i] = (rank * k / n.max(1)).min(k - 1);
        }
        candidates.push(assignment);
    }
    let distance = |x: &Vector6<f64>, centres: &[Vector6<f64>]| {
        centres
            .iter()
            .map(|c| (x - c).norm_squared())
            .fold(f64::INFINITY, f64::min)
    };
    let mut centres = vec![points[0]];
    while centres.len() < k {
        let Some(farthest) = (0..n).max_by(|&a, &b| {
            distance(&points[a], &centres).total_cmp(&distance(&points[b], &centres))
        }) else {
            break;
        };
        centres.push(points[farthest]);
    }
    let mut assignment = vec![0usize; n];
    for _ in 0..10 {
        for (i, x) in points.iter().enumerate() {
            assignment[i] = (0..centres.len())
                .min_by(|&a, &b| {
                    (x - centres[a])
                        .norm_squared()
                        .total_cmp(&(x - centres[b]).norm_squared())
                })
                .unwrap_or(0);
        }
        for (c, centre) in centres.iter_mut().enumerate() {
            let members: Vec<&Vector6<f64>> = (0..n)
                .filter(|&i| assignment[i] == c)
                .map(|i| &points[i])
                .collect();
            if !members.is_empty() {
                *centre = members.iter().copied().sum::<Vector6<f64>>() / members.len() as f64;
            }
        }
    }
    candidates.push(assignment);
    candidates
}

/// Runs EM for `k` components from each initialisation and keeps the best;
/// returns the mixture, its mean log-likelihood per point and the
/// iterations spent.
fn expectation_maximisation(
    points: &[Vector6<f64>],
    active: &[usize],
    k: usize,
    max_iterations: usize,
) -> Option<(Mixture, f64, usize)> {
    let mut best: Option<(Mixture, f64)> = None;
    let mut iterations = 0;
    for assignment in initial_assignments(points, active, k) {
        if let Some((mixture, log_likelihood, spent)) =
            em_from(points, k, &assignment, max_iterations)
        {
            iterations += spent;
            if best.as_ref().is_none_or(|(_, l)| log_likelihood > *l) {
                best = Some((mixture, log_likelihood));
            }
        }
    }
    best.map(|(m, l)| (m, l, iterations))
}

fn em_from(
    points: &[Vector6<f64>],
    k: usize,
    assignment: &[usize],
    max_iterations: usize,
) -> Option<(Mixture, f64, usize)> {
    let n = points.len();
    let ridge = Matrix6::identity() * 1e-6;
    let mut responsibilities: Vec<[f64; MAX_COMPONENTS]> = assignment
        .iter()
        .map(|&a| {
            let mut r = [0.0; MAX_COMPONENTS];
            r[a] = 1.0;
            r
        })
        .collect();
    let mut mixture = Mixture {
        k,
        weights: [0.0; MAX_COMPONENTS],
        means: [Vector6::zeros(); MAX_COMPONENTS],
        covs: [Matrix6::identity(); MAX_COMPONENTS],
    };
    let (mut previous, mut log_likelihood, mut iterations) = (f64::NEG_INFINITY, 0.0, 0);
    for _ in 0..max_iterations.max(1) {
        iterations += 1;
        // M step.
        for c in 0..k {
            let mass: f64 = responsibilities.iter().map(|r| r[c]).sum();
            if mass <= 1e-9 * n as f64 {
                return None; // an empty component: this k does not fit
            }
            let mean = points
                .iter()
                .zip(&responsibilities)
                .map(|(x, r)| x * r[c])
                .sum::<Vector6<f64>>()
                / mass;
            let mut cov = Matrix6::zeros();
            for (x, r) in points.iter().zip(&responsibilities) {
                let e = x - mean;
                cov += e * e.transpose() * r[c];
            }
            mixture.weights[c] = mass / n as f64;
            mixture.means[c] = mean;
            mixture.covs[c] = cov / mass + ridge;
        }
        // E step.
        let factors = component_factors(&mixture)?;
        log_likelihood = 0.0;
        for (x, r) in points.iter().zip(responsibilities.iter_mut()) {
            let densities = log_densities(&mixture, &factors, x);
            let total = log_sum_exp(&densities[..k]);
            log_likelihood += total;
            for c in 0..k {
                r[c] = (densities[c] - total).exp();
            }
        }
        log_likelihood /= n as f64;
        if (log_likelihood - previous).abs() < 1e-5 {
            break;
        }
        previous = log_likelihood;
    }
    Some((mixture, log_likelihood, iterations))
}

/// Fits 1…max components by EM and returns a mixture when BIC prefers one.
fn choose_mixture(
    particles: &Particles,
    mean: &Isometry3<f64>,
    config: &FitConfig,
    diagnostics: &mut FitDiagnostics,
) -> Option<Fitted> {
    // A deterministic subsample (systematic, offset ½) keeps EM's cost
    // bounded and its result reproducible.
    let n = config.em_points.min(particles.len()).max(1);
    let indices = particles.weights().systematic_with_offset(n, 0.5);
    let subsample: Vec<Isometry3<f64>> = indices.iter().map(|&i| particles.poses()[i]).collect();
    let raw = tangent_points(&subsample, mean);
    // Standardise; coordinates without spread become zero.
    let count = raw.len() as f64;
    let centre: Vector6<f64> = raw.iter().sum::<Vector6<f64>>() / count;
    let spread = raw
        .iter()
        .map(|x| (x - centre).component_mul(&(x - centre)))
        .sum::<Vector6<f64>>()
        .map(|v| (v / count).sqrt());
    let active: Vec<usize> = (0..6).filter(|&j| spread[j] > 1e-12).collect();
    if active.is_empty() {
        return None;
    }
    let standardise = |x: &Vector6<f64>| {
        Vector6::from_fn(|j, _| {
            if spread[j] > 1e-12 {
                (x[j] - centre[j]) / spread[j]
            } else {
                0.0
            }
        })
    };
    let points: Vec<Vector6<f64>> = raw.iter().map(standardise).collect();
    let d = active.len() as f64;
    let mut best: Option<(usize, f64, Mixture)> = None;
    let mut single_log_likelihood = 0.0;
    for k in 1..=config.max_components.clamp(1, MAX_COMPONENTS) {
        let Some((mixture, mean_log_likelihood, iterations)) =
            expectation_maximisation(&points, &active, k, config.max_em_iterations)
        else {
            diagnostics.bic.push(f64::INFINITY);
            continue;
        };
        diagnostics.em_iterations += iterations;
        let log_likelihood = mean_log_likelihood * count;
        let parameters = k as f64 * (d + d * (d + 1.0) / 2.0) + (k as f64 - 1.0);
        let bic = -2.0 * log_likelihood + parameters * count.ln();
        diagnostics.bic.push(bic);
        if k == 1 {
            single_log_likelihood = log_likelihood;
            best = Some((1, bic, mixture));
        } else if let Some((_, best_bic, _)) = &best
            && bic < best_bic - config.bic_margin
        {
            diagnostics.log_likelihood_gain = log_likelihood - single_log_likelihood;
            best = Some((k, bic, mixture));
        }
    }
    let (k, _, mixture) = best?;
    if k == 1 {
        return None;
    }
    diagnostics.components = k;
    // Responsibilities of every particle (not only the subsample), then a
    // Karcher fit per component.
    let factors = component_factors(&mixture)?;
    let w = particles.weights().normalized();
    let all = tangent_points(particles.poses(), mean);
    let mut component_weights = vec![Vec::with_capacity(all.len()); k];
    for (x, wi) in all.iter().zip(&w) {
        let densities = log_densities(&mixture, &factors, &standardise(x));
        let total = log_sum_exp(&densities[..k]);
        for (c, weights) in component_weights.iter_mut().enumerate() {
            weights.push(wi * (densities[c] - total).exp());
        }
    }
    let mut components = Vec::with_capacity(k);
    for weights in component_weights {
        let mass: f64 = weights.iter().sum();
        if mass <= 0.0 {
            continue;
        }
        let normalised: Vec<f64> = weights.iter().map(|x| x / mass).collect();
        let (component_mean, _, _) = karcher(particles.poses(), &normalised);
        components.push(MixtureComponent {
            weight: mass,
            gaussian: moments(particles.poses(), &normalised, &component_mean),
        });
    }
    components.sort_by(|a, b| b.weight.total_cmp(&a.weight));
    Some(Fitted::Mixture(components))
}

impl Particles {
    /// Roughening against depletion (Gordon, Salmond & Smith): each pose is
    /// moved by a world-side perturbation whose σ per coordinate is `k` ×
    /// the weighted spread of that coordinate × N^(−1/6). `k` ≈ 0.2.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3};
    /// use rand::SeedableRng;
    /// use sigmatask::belief::PoseGaussian;
    /// let belief = PoseGaussian::new(Isometry3::identity(), Matrix3::identity() * 1e-4, Matrix3::identity() * 1e-6).unwrap();
    /// let mut rng = rand::rngs::StdRng::seed_from_u64(2);
    /// let mut p = belief.sample(1000, &mut rng);
    /// let before = p.poses()[0];
    /// p.roughen(0.2, &mut rng);
    /// assert_ne!(p.poses()[0], before);
    /// ```
    pub fn roughen<R: Rng + ?Sized>(&mut self, k: f64, rng: &mut R) {
        if self.is_empty() {
            return;
        }
        let mean = karcher_mean(self);
        let w = self.weights.normalized();
        let (mut var_r, mut var_t) = (Vector3::zeros(), Vector3::zeros());
        for (pose, wi) in self.poses.iter().zip(&w) {
            let (r, t) = super::left_perturbation(&mean, pose);
            var_r += r.component_mul(&r) * *wi;
            var_t += t.component_mul(&t) * *wi;
        }
        let scale = k * (self.len() as f64).powf(-1.0 / 6.0);
        let (sigma_r, sigma_t) = (
            var_r.map(|v| v.sqrt() * scale),
            var_t.map(|v| v.sqrt() * scale),
        );
        for pose in &mut self.poses {
            let dr = sigma_r.component_mul(&normal_vector(rng));
            let dt = sigma_t.component_mul(&normal_vector(rng));
            *pose = Isometry3::from_parts(
                Translation3::from(pose.translation.vector + dt),
                exp(&dr) * pose.rotation,
            );
        }
    }
}
