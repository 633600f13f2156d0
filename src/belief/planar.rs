//! Beliefs on the table plane, SE(2): `(x, y, θ)` with θ the yaw about the
//! world z axis. A planar grasp filters these; the height and the tilt of
//! the part are carried along unchanged.

use super::covariance::{sqrt_psd, symmetrized, validated};
use super::particles::{LogWeights, normal_vector};
use super::{BeliefError, wrap_angle};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use serde::Serialize;

/// A Gaussian on `(x, y, θ)`; θ is wrapped to `(−π, π]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanarGaussian {
    mean: Vector3<f64>,
    cov: Matrix3<f64>,
}

impl PlanarGaussian {
    /// A planar belief; the covariance must be symmetric PSD and finite.
    ///
    /// ```
    /// use nalgebra::{Matrix3, Vector3};
    /// use sigmatask::belief::PlanarGaussian;
    /// assert!(PlanarGaussian::new(Vector3::new(0.0, 0.0, 4.0), Matrix3::identity()).is_ok());
    /// assert!(PlanarGaussian::new(Vector3::zeros(), -Matrix3::identity()).is_err());
    /// ```
    pub fn new(mean: Vector3<f64>, cov: Matrix3<f64>) -> Result<PlanarGaussian, BeliefError> {
        if mean.iter().any(|x| !x.is_finite()) {
            return Err(BeliefError::NotFinite {
                what: "planar mean",
            });
        }
        let cov = validated(&cov, "planar covariance")?;
        Ok(PlanarGaussian::from_parts(mean, cov))
    }

    pub(crate) fn from_parts(mean: Vector3<f64>, cov: Matrix3<f64>) -> PlanarGaussian {
        PlanarGaussian {
            mean: Vector3::new(mean.x, mean.y, wrap_angle(mean.z)),
            cov: symmetrized(&cov),
        }
    }

    /// `(x, y, θ)` (m, m, rad).
    pub fn mean(&self) -> &Vector3<f64> {
        &self.mean
    }

    /// The covariance of `(x, y, θ)`.
    pub fn cov(&self) -> &Matrix3<f64> {
        &self.cov
    }

    /// `n` equally weighted particles drawn from this belief, at the given
    /// height and tilt (see [`PlanarParticles`]).
    ///
    /// ```
    /// use nalgebra::{Matrix3, UnitQuaternion, Vector3};
    /// use rand::SeedableRng;
    /// use sigmatask::belief::PlanarGaussian;
    /// let belief = PlanarGaussian::new(Vector3::zeros(), Matrix3::identity() * 1e-6).unwrap();
    /// let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    /// let particles = belief.sample(100, 0.055, UnitQuaternion::identity(), &mut rng);
    /// assert_eq!(particles.len(), 100);
    /// ```
    pub fn sample<R: Rng + ?Sized>(
        &self,
        n: usize,
        height: f64,
        tilt: UnitQuaternion<f64>,
        rng: &mut R,
    ) -> PlanarParticles {
        let l = sqrt_psd(&self.cov);
        let states = (0..n)
            .map(|_| {
                let s = self.mean + l * normal_vector(rng);
                Vector3::new(s.x, s.y, wrap_angle(s.z))
            })
            .collect();
        PlanarParticles::uniform(states, height, tilt)
    }
}

/// Weighted particles over SE(2): each state is `(x, y, θ)`; every particle
/// shares one height `z` and one tilt `T` (the part's rotation with its yaw
/// removed), so its 3-D pose is `R = Rz(θ) T`, `t = (x, y, z)`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanarParticles {
    states: Vec<Vector3<f64>>,
    weights: LogWeights,
    height: f64,
    tilt: UnitQuaternion<f64>,
}

impl PlanarParticles {
    /// Equally weighted particles.
    pub fn uniform(
        states: Vec<Vector3<f64>>,
        height: f64,
        tilt: UnitQuaternion<f64>,
    ) -> PlanarParticles {
        let weights = LogWeights::uniform(states.len());
        PlanarParticles {
            states,
            weights,
            height,
            tilt,
        }
    }

    /// The number of particles.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// True when there is no particle.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The states `(x, y, θ)`.
    pub fn states(&self) -> &[Vector3<f64>] {
        &self.states
    }

    /// Mutable states, for a motion model that moves every particle.
    pub fn states_mut(&mut self) -> &mut [Vector3<f64>] {
        &mut self.states
    }

    /// The normalised log-weights.
    pub fn weights(&self) -> &LogWeights {
        &self.weights
    }

    /// Mutable weights, for a measurement update.
    pub fn weights_mut(&mut self) -> &mut LogWeights {
        &mut self.weights
    }

    /// The 3-D pose of particle `i`.
    ///
    /// ```
    /// use nalgebra::{UnitQuaternion, Vector3};
    /// use sigmatask::belief::PlanarParticles;
    /// let p = PlanarParticles::uniform(vec![Vector3::new(0.1, 0.2, 0.0)], 0.055, UnitQuaternion::identity());
    /// assert_eq!(p.pose(0).translation.vector, Vector3::new(0.1, 0.2, 0.055));
    /// ```
    pub fn pose(&self, i: usize) -> Isometry3<f64> {
        let s = self.states[i];
        Isometry3::from_parts(
            Translation3::new(s.x, s.y, self.height),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), s.z) * self.tilt,
        )
    }

    /// Systematic resampling to `n` equally weighted particles.
    pub fn resample<R: Rng + ?Sized>(&mut self, n: usize, rng: &mut R) {
        let indices = self.weights.systematic_indices(n, rng);
        self.states = indices.iter().map(|&i| self.states[i]).collect();
        self.weights = LogWeights::uniform(n);
    }

    /// Roughening against depletion: each state jittered by a normal draw
    /// with σ = `k` × (weighted spread of that coordinate) × N^(−1/3).
    pub fn roughen<R: Rng + ?Sized>(&mut self, k: f64, rng: &mut R) {
        let Ok(fit) = self.fit() else {
            return;
        };
        let scale = k * (self.len().max(1) as f64).powf(-1.0 / 3.0);
        let spread = fit.cov.diagonal().map(|v| v.max(0.0).sqrt() * scale);
        for s in &mut self.states {
            let z = normal_vector(rng);
            *s += spread.component_mul(&z);
            s.z = wrap_angle(s.z);
        }
    }

    /// The weighted Gaussian of the states: circular mean for θ, covariance
    /// from wrapped differences, unbiased by `1 − Σ w²`.
    ///
    /// ```
    /// use nalgebra::{UnitQuaternion, Vector3};
    /// use sigmatask::belief::PlanarParticles;
    /// let pi = std::f64::consts::PI;
    /// let p = PlanarParticles::uniform(vec![Vector3::new(0.0, 0.0, pi - 0.1), Vector3::new(0.0, 0.0, -pi + 0.1)], 0.0, UnitQuaternion::identity());
    /// let fit = p.fit().unwrap();
    /// assert!((fit.mean().z.abs() - pi).abs() < 1e-12); // the mean of ±(π − 0.1) is π, not 0
    /// ```
    pub fn fit(&self) -> Result<PlanarGaussian, BeliefError> {
        if self.is_empty() {
            return Err(BeliefError::Empty {
                what: "planar particles",
            });
        }
        let w = self.weights.normalized();
        let (mut mean, mut sin, mut cos) = (Vector3::zeros(), 0.0, 0.0);
        for (s, wi) in self.states.iter().zip(&w) {
            mean.x += wi * s.x;
            mean.y += wi * s.y;
            sin += wi * s.z.sin();
            cos += wi * s.z.cos();
        }
        mean.z = sin.atan2(cos);
        let mut cov = Matrix3::zeros();
        for (s, wi) in self.states.iter().zip(&w) {
            let d = Vector3::new(s.x - mean.x, s.y - mean.y, wrap_angle(s.z - mean.z));
            cov += d * d.transpose() * *wi;
        }
        let correction = 1.0 - w.iter().map(|x| x * x).sum::<f64>();
        if correction > 1e-12 {
            cov /= correction;
        }
        Ok(PlanarGaussian::from_parts(mean, cov))
    }

    /// The same particles as SE(3) particles, with their weights.
    pub fn to_pose_particles(&self) -> super::Particles {
        let poses = (0..self.len()).map(|i| self.pose(i)).collect();
        super::Particles::with_weights(poses, self.weights.clone())
    }
}
