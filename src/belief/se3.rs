//! The coupled Gaussian on SE(3) (Barfoot & Furgale 2014): one 6×6
//! covariance of `ξ = [ρ; φ]` (translation first), `T = exp(ξ^) T̄`. Kept
//! beside the decoupled model so that what the decoupling drops can be
//! measured.

use super::covariance::{sqrt_psd, symmetrized, validated};
use super::particles::normal_vector;
use super::so3::{exp, hat, left_jacobian, left_jacobian_inverse, log};
use super::{BeliefError, Particles, PoseGaussian};
use nalgebra::{Isometry3, Matrix3, Matrix6, Translation3, Vector3, Vector6};
use rand::Rng;
use serde::Serialize;

/// The SE(3) exponential: `exp([ρ; φ]^)`, rotation `exp(φ)`, translation `J(φ) ρ`.
///
/// ```
/// use approx::assert_relative_eq;
/// use nalgebra::Vector6;
/// use sigmatask::belief::PoseGaussianSe3;
/// let xi = Vector6::new(0.1, -0.2, 0.3, 0.4, 0.5, -0.6);
/// assert_relative_eq!(PoseGaussianSe3::log(&PoseGaussianSe3::exp(&xi)), xi, epsilon = 1e-12);
/// ```
fn se3_exp(xi: &Vector6<f64>) -> Isometry3<f64> {
    let rho = xi.fixed_rows::<3>(0).into_owned();
    let phi = xi.fixed_rows::<3>(3).into_owned();
    Isometry3::from_parts(Translation3::from(left_jacobian(&phi) * rho), exp(&phi))
}

fn se3_log(t: &Isometry3<f64>) -> Vector6<f64> {
    let phi = log(&t.rotation);
    let rho = left_jacobian_inverse(&phi) * t.translation.vector;
    Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// The adjoint `Ad(T) = [[C, [r]x C], [0, C]]` for `ξ = [ρ; φ]`.
fn adjoint(t: &Isometry3<f64>) -> Matrix6<f64> {
    let c = *t.rotation.to_rotation_matrix().matrix();
    let mut ad = Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&c);
    ad.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(hat(&t.translation.vector) * c));
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&c);
    ad
}

/// A pose belief with a coupled 6×6 covariance of `ξ = [ρ; φ]`,
/// `T = exp(ξ^) T̄` (left perturbation, translation first).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseGaussianSe3 {
    mean: Isometry3<f64>,
    cov: Matrix6<f64>,
}

impl PoseGaussianSe3 {
    /// A belief from its mean and 6×6 covariance (finite, symmetric, PSD).
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix6};
    /// use sigmatask::belief::PoseGaussianSe3;
    /// assert!(PoseGaussianSe3::new(Isometry3::identity(), Matrix6::identity() * 1e-4).is_ok());
    /// assert!(PoseGaussianSe3::new(Isometry3::identity(), -Matrix6::identity()).is_err());
    /// ```
    pub fn new(mean: Isometry3<f64>, cov: Matrix6<f64>) -> Result<PoseGaussianSe3, BeliefError> {
        Ok(PoseGaussianSe3 {
            mean,
            cov: validated(&cov, "SE(3) covariance")?,
        })
    }

    /// The mean pose.
    pub fn mean(&self) -> &Isometry3<f64> {
        &self.mean
    }

    /// The covariance of `[ρ; φ]`.
    pub fn cov(&self) -> &Matrix6<f64> {
        &self.cov
    }

    /// The SE(3) exponential map `exp([ρ; φ]^)`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Vector6};
    /// use sigmatask::belief::PoseGaussianSe3;
    /// assert_eq!(PoseGaussianSe3::exp(&Vector6::zeros()), Isometry3::identity());
    /// ```
    pub fn exp(xi: &Vector6<f64>) -> Isometry3<f64> {
        se3_exp(xi)
    }

    /// The SE(3) logarithm map, inverse of [`exp`](Self::exp) for |φ| < π.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Vector6};
    /// use sigmatask::belief::PoseGaussianSe3;
    /// assert_eq!(PoseGaussianSe3::log(&Isometry3::translation(1.0, 0.0, 0.0)), Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0));
    /// ```
    pub fn log(t: &Isometry3<f64>) -> Vector6<f64> {
        se3_log(t)
    }

    /// The adjoint of a pose, `Ad(T) = [[C, [r]x C], [0, C]]`.
    ///
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::{Isometry3, Vector3, Vector6};
    /// use sigmatask::belief::PoseGaussianSe3;
    /// // T exp(ξ^) T⁻¹ = exp((Ad(T) ξ)^)
    /// let t = Isometry3::new(Vector3::new(0.3, -0.1, 0.2), Vector3::new(0.2, 0.5, -0.4));
    /// let xi = Vector6::new(0.01, 0.02, -0.03, 0.02, -0.01, 0.03);
    /// let lhs = t * PoseGaussianSe3::exp(&xi) * t.inverse();
    /// let rhs = PoseGaussianSe3::exp(&(PoseGaussianSe3::adjoint(&t) * xi));
    /// assert_relative_eq!(lhs.to_homogeneous(), rhs.to_homogeneous(), epsilon = 1e-12);
    /// ```
    pub fn adjoint(t: &Isometry3<f64>) -> Matrix6<f64> {
        adjoint(t)
    }

    /// The belief of `self · other` (first order): `Σ = Σ1 + Ad(T̄1) Σ2 Ad(T̄1)ᵀ`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix6};
    /// use sigmatask::belief::PoseGaussianSe3;
    /// let a = PoseGaussianSe3::new(Isometry3::identity(), Matrix6::identity() * 1e-4).unwrap();
    /// assert_eq!(a.compose(&a).cov()[(0, 0)], 2e-4);
    /// ```
    pub fn compose(&self, other: &PoseGaussianSe3) -> PoseGaussianSe3 {
        let ad = adjoint(&self.mean);
        PoseGaussianSe3 {
            mean: self.mean * other.mean,
            cov: symmetrized(&(self.cov + ad * other.cov * ad.transpose())),
        }
    }

    /// The belief of the inverse pose: `Σ' = Ad(T̄⁻¹) Σ Ad(T̄⁻¹)ᵀ`.
    ///
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::{Isometry3, Matrix6, Vector3};
    /// use sigmatask::belief::PoseGaussianSe3;
    /// let mean = Isometry3::new(Vector3::new(1.0, 0.0, 0.0), Vector3::z());
    /// let a = PoseGaussianSe3::new(mean, Matrix6::identity() * 1e-4).unwrap();
    /// assert_relative_eq!(a.inverse().inverse().cov(), a.cov(), epsilon = 1e-15);
    /// ```
    pub fn inverse(&self) -> PoseGaussianSe3 {
        let inverse = self.mean.inverse();
        let ad = adjoint(&inverse);
        PoseGaussianSe3 {
            mean: inverse,
            cov: symmetrized(&(ad * self.cov * ad.transpose())),
        }
    }

    /// The same distribution, to first order, as a coupled belief: with
    /// `ρ = ξ_t + [t̄]x ξ_R`, `φ = ξ_R`.
    ///
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::{Isometry3, Matrix3};
    /// use sigmatask::belief::{PoseGaussian, PoseGaussianSe3};
    /// let d = PoseGaussian::new(Isometry3::translation(0.2, 0.0, 0.0), Matrix3::identity() * 1e-4, Matrix3::identity() * 1e-6).unwrap();
    /// let (back, _) = PoseGaussianSe3::from_decoupled(&d).to_decoupled();
    /// assert_relative_eq!(back.cov_trans(), d.cov_trans(), epsilon = 1e-15);
    /// ```
    pub fn from_decoupled(belief: &PoseGaussian) -> PoseGaussianSe3 {
        let m = decoupling_map(&belief.mean().translation.vector, 1.0);
        let mut block = Matrix6::zeros();
        block
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(belief.cov_trans());
        block
            .fixed_view_mut::<3, 3>(3, 3)
            .copy_from(belief.cov_rot());
        PoseGaussianSe3 {
            mean: *belief.mean(),
            cov: symmetrized(&(m * block * m.transpose())),
        }
    }

    /// The decoupled belief of the same pose (`ξ_t = ρ − [t̄]x φ`, `ξ_R = φ`),
    /// and the cross-covariance `Cov(ξ_t, ξ_R)` it has to drop.
    pub fn to_decoupled(&self) -> (PoseGaussian, Matrix3<f64>) {
        let m = decoupling_map(&self.mean.translation.vector, -1.0);
        let full = m * self.cov * m.transpose();
        let cov_trans = full.fixed_view::<3, 3>(0, 0).into_owned();
        let cov_rot = full.fixed_view::<3, 3>(3, 3).into_owned();
        let cross = full.fixed_view::<3, 3>(0, 3).into_owned();
        (
            PoseGaussian::from_parts(self.mean, cov_rot, cov_trans),
            cross,
        )
    }

    /// `n` equally weighted particles, `T = exp((L z)^) T̄`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix6};
    /// use rand::SeedableRng;
    /// use sigmatask::belief::PoseGaussianSe3;
    /// let a = PoseGaussianSe3::new(Isometry3::identity(), Matrix6::identity() * 1e-4).unwrap();
    /// assert_eq!(a.sample(10, &mut rand::rngs::StdRng::seed_from_u64(0)).len(), 10);
    /// ```
    pub fn sample<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Particles {
        let l = sqrt_psd(&self.cov);
        let poses = (0..n)
            .map(|_| {
                let (a, b) = (normal_vector(rng), normal_vector(rng));
                let z = Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z);
                se3_exp(&(l * z)) * self.mean
            })
            .collect();
        Particles::uniform(poses)
    }

    /// The perturbation `ξ = log(T T̄⁻¹)` that takes the mean to `pose`.
    pub fn perturbation_to(&self, pose: &Isometry3<f64>) -> Vector6<f64> {
        se3_log(&(pose * self.mean.inverse()))
    }
}

/// `[[I, s[t]x], [0, I]]`: s = 1 maps decoupled `[ξ_t; ξ_R]` to `[ρ; φ]`, s = −1 back.
fn decoupling_map(t: &Vector3<f64>, sign: f64) -> Matrix6<f64> {
    let mut m = Matrix6::identity();
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(hat(t) * sign));
    m
}
