//! Weighted particle sets over SE(3), with normalised log-weights, the
//! effective sample size, systematic resampling and roughening.

use super::BeliefError;
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::Serialize;

/// A standard normal 3-vector.
pub(crate) fn normal_vector<R: Rng + ?Sized>(rng: &mut R) -> Vector3<f64> {
    Vector3::new(
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    )
}

/// A standard normal 6-vector.
pub(crate) fn normal_vector6<R: Rng + ?Sized>(rng: &mut R) -> nalgebra::Vector6<f64> {
    let a = normal_vector(rng);
    let b = normal_vector(rng);
    nalgebra::Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

/// Log-weights kept normalised: `log Σ exp(wᵢ) = 0`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogWeights {
    values: Vec<f64>,
}

/// What a measurement update did to the weights.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Update {
    /// The weights were updated and normalised; the log of the evidence
    /// (the mean likelihood of the measurement under the prior) is given.
    Updated {
        /// `log Σ wᵢ p(y | xᵢ)`, the measurement's log-evidence.
        log_evidence: f64,
    },
    /// No particle explains the measurement (every likelihood is zero or
    /// not finite): the weights are left as they were.
    Contradicted,
}

impl LogWeights {
    /// `n` equal weights.
    ///
    /// ```
    /// use sigmatask::belief::LogWeights;
    /// let w = LogWeights::uniform(4);
    /// assert!((w.normalized()[0] - 0.25).abs() < 1e-15);
    /// ```
    pub fn uniform(n: usize) -> LogWeights {
        LogWeights {
            values: vec![-(n.max(1) as f64).ln(); n],
        }
    }

    /// Weights from unnormalised log-weights; fails when none is finite.
    ///
    /// ```
    /// use sigmatask::belief::LogWeights;
    /// let w = LogWeights::from_log(vec![0.0, 2f64.ln()]).unwrap();
    /// assert!((w.normalized()[1] - 2.0 / 3.0).abs() < 1e-15);
    /// assert!(LogWeights::from_log(vec![f64::NEG_INFINITY]).is_err());
    /// ```
    pub fn from_log(values: Vec<f64>) -> Result<LogWeights, BeliefError> {
        let mut w = LogWeights { values };
        match w.normalize() {
            true => Ok(w),
            false => Err(BeliefError::DegenerateWeights),
        }
    }

    /// The number of weights.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True when there is no weight.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The normalised log-weights.
    pub fn log_values(&self) -> &[f64] {
        &self.values
    }

    /// The weights, summing to one.
    pub fn normalized(&self) -> Vec<f64> {
        self.values.iter().map(|v| v.exp()).collect()
    }

    /// Normalises in place; false (and unchanged) when no weight is finite.
    fn normalize(&mut self) -> bool {
        let max = self
            .values
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
        if !max.is_finite() {
            return false;
        }
        let total: f64 = self
            .values
            .iter()
            .map(|v| if v.is_nan() { 0.0 } else { (v - max).exp() })
            .sum();
        let log_total = max + total.ln();
        for v in &mut self.values {
            *v = if v.is_nan() {
                f64::NEG_INFINITY
            } else {
                *v - log_total
            };
        }
        true
    }

    /// Bayes' rule: adds `log p(y | xᵢ)` to each weight and normalises. A
    /// measurement that no particle explains is reported, never NaN.
    ///
    /// ```
    /// use sigmatask::belief::{LogWeights, Update};
    /// let mut w = LogWeights::uniform(2);
    /// assert!(matches!(w.update(&[0.0, f64::NEG_INFINITY]), Update::Updated { .. }));
    /// assert_eq!(w.normalized(), vec![1.0, 0.0]);
    /// assert_eq!(w.update(&[f64::NEG_INFINITY, f64::NEG_INFINITY]), Update::Contradicted);
    /// assert_eq!(w.normalized(), vec![1.0, 0.0]);
    /// ```
    pub fn update(&mut self, log_likelihoods: &[f64]) -> Update {
        let mut next: Vec<f64> = self
            .values
            .iter()
            .zip(log_likelihoods)
            .map(|(w, l)| w + l)
            .collect();
        let max = next
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
        if !max.is_finite() || next.len() != self.values.len() {
            return Update::Contradicted;
        }
        let log_evidence = max
            + next
                .iter()
                .map(|v| if v.is_finite() { (v - max).exp() } else { 0.0 })
                .sum::<f64>()
                .ln();
        for v in &mut next {
            if !v.is_finite() {
                *v = f64::NEG_INFINITY;
            }
        }
        self.values = next;
        self.normalize();
        Update::Updated { log_evidence }
    }

    /// The effective sample size `1 / Σ wᵢ²`, between 1 and N.
    ///
    /// ```
    /// use sigmatask::belief::LogWeights;
    /// assert!((LogWeights::uniform(10).effective_sample_size() - 10.0).abs() < 1e-9);
    /// ```
    pub fn effective_sample_size(&self) -> f64 {
        1.0 / self.values.iter().map(|v| (2.0 * v).exp()).sum::<f64>()
    }

    /// Systematic resampling: `n` indices, one uniform offset, each index
    /// drawn in proportion to its weight with the least variance.
    ///
    /// ```
    /// use rand::SeedableRng;
    /// use sigmatask::belief::LogWeights;
    /// let w = LogWeights::from_log(vec![0.0, 3f64.ln()]).unwrap();
    /// let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    /// let picks = w.systematic_indices(4, &mut rng);
    /// assert_eq!(picks.iter().filter(|&&i| i == 1).count(), 3);
    /// ```
    pub fn systematic_indices<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Vec<usize> {
        self.systematic_with_offset(n, rng.random::<f64>())
    }

    /// Systematic resampling with a given offset in `[0, 1)` (in units of
    /// the step `1/n`): deterministic, for subsampling without a seed.
    pub(crate) fn systematic_with_offset(&self, n: usize, offset: f64) -> Vec<usize> {
        let weights = self.normalized();
        let mut indices = Vec::with_capacity(n);
        if weights.is_empty() || n == 0 {
            return indices;
        }
        let step = 1.0 / n as f64;
        let mut target = offset * step;
        let mut cumulative = weights[0];
        let mut i = 0;
        for _ in 0..n {
            while target > cumulative && i + 1 < weights.len() {
                i += 1;
                cumulative += weights[i];
            }
            indices.push(i);
            target += step;
        }
        indices
    }
}

/// Weighted particles over SE(3): poses (`reference_from_part`) with
/// normalised log-weights.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Particles {
    pub(super) poses: Vec<Isometry3<f64>>,
    pub(super) weights: LogWeights,
}

impl Particles {
    /// Equally weighted particles.
    ///
    /// ```
    /// use nalgebra::Isometry3;
    /// use sigmatask::belief::Particles;
    /// let p = Particles::uniform(vec![Isometry3::identity(); 3]);
    /// assert_eq!(p.len(), 3);
    /// ```
    pub fn uniform(poses: Vec<Isometry3<f64>>) -> Particles {
        let weights = LogWeights::uniform(poses.len());
        Particles { poses, weights }
    }

    /// Particles with given weights; the counts must agree.
    pub(crate) fn with_weights(poses: Vec<Isometry3<f64>>, weights: LogWeights) -> Particles {
        debug_assert_eq!(poses.len(), weights.len());
        Particles { poses, weights }
    }

    /// Particles with unnormalised log-weights.
    ///
    /// ```
    /// use nalgebra::Isometry3;
    /// use sigmatask::belief::Particles;
    /// assert!(Particles::from_log_weights(vec![Isometry3::identity()], vec![0.0, 1.0]).is_err());
    /// ```
    pub fn from_log_weights(
        poses: Vec<Isometry3<f64>>,
        log_weights: Vec<f64>,
    ) -> Result<Particles, BeliefError> {
        if poses.len() != log_weights.len() {
            return Err(BeliefError::LengthMismatch {
                particles: poses.len(),
                weights: log_weights.len(),
            });
        }
        Ok(Particles {
            poses,
            weights: LogWeights::from_log(log_weights)?,
        })
    }

    /// The number of particles.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// True when there is no particle.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The poses.
    pub fn poses(&self) -> &[Isometry3<f64>] {
        &self.poses
    }

    /// Mutable poses, for a motion model.
    pub fn poses_mut(&mut self) -> &mut [Isometry3<f64>] {
        &mut self.poses
    }

    /// The normalised log-weights.
    pub fn weights(&self) -> &LogWeights {
        &self.weights
    }

    /// Mutable weights, for a measurement update.
    pub fn weights_mut(&mut self) -> &mut LogWeights {
        &mut self.weights
    }

    /// The effective sample size.
    pub fn effective_sample_size(&self) -> f64 {
        self.weights.effective_sample_size()
    }

    /// Systematic resampling to `n` equally weighted particles.
    ///
    /// ```
    /// use nalgebra::Isometry3;
    /// use rand::SeedableRng;
    /// use sigmatask::belief::Particles;
    /// let poses = vec![Isometry3::translation(0.0, 0.0, 0.0), Isometry3::translation(1.0, 0.0, 0.0)];
    /// let mut p = Particles::from_log_weights(poses, vec![f64::NEG_INFINITY, 0.0]).unwrap();
    /// p.resample(5, &mut rand::rngs::StdRng::seed_from_u64(0));
    /// assert!(p.poses().iter().all(|q| q.translation.x == 1.0));
    /// ```
    pub fn resample<R: Rng + ?Sized>(&mut self, n: usize, rng: &mut R) {
        let indices = self.weights.systematic_indices(n, rng);
        self.poses = indices.iter().map(|&i| self.poses[i]).collect();
        self.weights = LogWeights::uniform(n);
    }
}
