//! The belief math: what every step reads and writes.
//!
//! Consumes nothing but numbers; produces pose beliefs and their
//! operations. Knows nothing of the language, the executor or any cell
//! (nalgebra and rand only).
//!
//! - [`so3`]: hat/vee, exp/log, the left Jacobian, Barfoot's brackets.
//! - [`PoseGaussian`]: a Gaussian on SO(3) × R³, left (world-side)
//!   perturbations `R = exp([ξ_R]x) R̄`, `t = t̄ + ξ_t`, separate Σ_R and Σ_t;
//!   compose (first and fourth order), inverse, fuse, part-frame
//!   covariances, σ, volume, the table-plane marginal, NEES.
//! - [`PoseGaussianSe3`]: the coupled 6×6 variant (Barfoot & Furgale), to
//!   measure what the decoupled model drops.
//! - [`Particles`] (SE(3)) and [`PlanarParticles`] (SE(2) at a fixed
//!   height and tilt): normalised log-weights, ESS, systematic resampling,
//!   roughening.
//! - [`moments`]: the mean and covariance of samples.
//! - Conversions: [`PoseGaussian::sample`], [`Particles::fit`] (Karcher
//!   mean, covariance, multimodality by EM + BIC).

mod correlated;
pub mod covariance;
mod fit;
pub mod moments;
mod particles;
mod planar;
mod pose;
mod se3;
pub mod so3;

pub use correlated::CorrelatedPose;
pub use fit::{FitConfig, FitDiagnostics, FitReport, Fitted, MixtureComponent};
pub(crate) use particles::normal_vector6;
pub use particles::{LogWeights, Particles, Update};
pub use planar::{PlanarGaussian, PlanarParticles};
pub use pose::{DroppedCrossCovariance, PoseGaussian, left_perturbation, left_perturbed};
pub use se3::PoseGaussianSe3;

use nalgebra::Vector3;
use serde::Serialize;

/// σ per axis: translation (m) and rotation (rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sigmas {
    /// σ of x, y, z (m).
    pub trans: Vector3<f64>,
    /// σ of rx, ry, rz (rad).
    pub rot: Vector3<f64>,
}

/// Why a belief could not be built or computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BeliefError {
    /// A number is NaN or infinite.
    #[error("the {what} is not finite")]
    NotFinite {
        /// Which matrix or vector.
        what: &'static str,
    },
    /// A covariance is not symmetric.
    #[error("the {what} is not symmetric (largest asymmetry {asymmetry:e})")]
    NotSymmetric {
        /// Which matrix.
        what: &'static str,
        /// The largest |Aᵢⱼ − Aⱼᵢ|.
        asymmetry: f64,
    },
    /// A covariance has a negative eigenvalue.
    #[error("the {what} is not positive semi-definite (smallest eigenvalue {min_eigenvalue:e})")]
    NotPositiveSemidefinite {
        /// Which matrix.
        what: &'static str,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// A matrix that must be inverted is singular.
    #[error("{what} is singular")]
    Singular {
        /// Which matrix.
        what: &'static str,
    },
    /// Nothing to work on.
    #[error("no {what}")]
    Empty {
        /// What is missing.
        what: &'static str,
    },
    /// Every weight is zero.
    #[error("every particle weight is zero")]
    DegenerateWeights,
    /// Particles and weights of different counts.
    #[error("{particles} particles but {weights} weights")]
    LengthMismatch {
        /// Particles given.
        particles: usize,
        /// Weights given.
        weights: usize,
    },
}

/// An angle wrapped to `(−π, π]`.
///
/// ```
/// use sigmatask::belief::wrap_angle;
/// let pi = std::f64::consts::PI;
/// assert!((wrap_angle(3.0 * pi / 2.0) + pi / 2.0).abs() < 1e-12);
/// assert_eq!(wrap_angle(pi), pi);
/// ```
pub fn wrap_angle(angle: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let wrapped = angle - two_pi * (angle / two_pi).round();
    if wrapped <= -std::f64::consts::PI {
        wrapped + two_pi
    } else {
        wrapped
    }
}
