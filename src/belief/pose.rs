//! The perception belief: a Gaussian on SO(3) × R³ with separate rotation
//! and translation covariances (Nguyen & Pham's choice).
//!
//! Convention, written once: perturbations are on the **left** (world side),
//! `R = exp([ξ_R]x) R̄`, `t = t̄ + ξ_t`, with `ξ_R ~ N(0, Σ_R)` and
//! `ξ_t ~ N(0, Σ_t)` independent. A pose maps the part's frame into its
//! reference frame (`base_from_part`).

use super::covariance::{symmetrized, validated};
use super::planar::PlanarGaussian;
use super::so3::{bracket, bracket2, exp, hat, left_jacobian_inverse, log};
use super::{BeliefError, Sigmas};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

/// A pose belief: mean pose and the covariances of the left perturbations
/// of its rotation (rad²) and translation (m²).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseGaussian {
    mean: Isometry3<f64>,
    cov_rot: Matrix3<f64>,
    cov_trans: Matrix3<f64>,
}

/// What the decoupled compose drops: the cross-covariance
/// `Cov(ξ_t, ξ_R) = −[R̄1 t̄2]x Σ_R1` of the composed pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DroppedCrossCovariance {
    /// `Cov(ξ_t, ξ_R)` (m·rad), rows translation, columns rotation.
    pub cov_trans_rot: Matrix3<f64>,
    /// The largest absolute correlation coefficient between a translation
    /// and a rotation axis: 0 means nothing is lost, 1 a full coupling.
    pub max_correlation: f64,
}

impl PoseGaussian {
    /// A belief from its mean and covariances; the covariances must be
    /// finite, symmetric and positive semi-definite.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3};
    /// use sigmatask::belief::PoseGaussian;
    /// let belief = PoseGaussian::new(Isometry3::identity(), Matrix3::identity() * 1e-4, Matrix3::identity() * 1e-6).unwrap();
    /// assert_eq!(belief.cov_rot()[(0, 0)], 1e-4);
    /// assert!(PoseGaussian::new(Isometry3::identity(), Matrix3::identity() * f64::NAN, Matrix3::zeros()).is_err());
    /// ```
    pub fn new(
        mean: Isometry3<f64>,
        cov_rot: Matrix3<f64>,
        cov_trans: Matrix3<f64>,
    ) -> Result<PoseGaussian, BeliefError> {
        if mean.translation.vector.iter().any(|x| !x.is_finite())
            || mean.rotation.coords.iter().any(|x| !x.is_finite())
        {
            return Err(BeliefError::NotFinite { what: "mean pose" });
        }
        Ok(PoseGaussian {
            mean,
            cov_rot: validated(&cov_rot, "rotation covariance")?,
            cov_trans: validated(&cov_trans, "translation covariance")?,
        })
    }

    /// An exactly known pose (zero covariances).
    ///
    /// ```
    /// use nalgebra::Isometry3;
    /// use sigmatask::belief::PoseGaussian;
    /// assert_eq!(PoseGaussian::exact(Isometry3::identity()).volume(), 0.0);
    /// ```
    pub fn exact(mean: Isometry3<f64>) -> PoseGaussian {
        PoseGaussian {
            mean,
            cov_rot: Matrix3::zeros(),
            cov_trans: Matrix3::zeros(),
        }
    }

    /// Internal constructor for results of operations on valid beliefs.
    pub(crate) fn from_parts(
        mean: Isometry3<f64>,
        cov_rot: Matrix3<f64>,
        cov_trans: Matrix3<f64>,
    ) -> PoseGaussian {
        PoseGaussian {
            mean,
            cov_rot: symmetrized(&cov_rot),
            cov_trans: symmetrized(&cov_trans),
        }
    }

    /// The mean pose.
    pub fn mean(&self) -> &Isometry3<f64> {
        &self.mean
    }

    /// Σ_R, the covariance of the rotation perturbation (rad², world axes).
    pub fn cov_rot(&self) -> &Matrix3<f64> {
        &self.cov_rot
    }

    /// Σ_t, the covariance of the translation perturbation (m², world axes).
    pub fn cov_trans(&self) -> &Matrix3<f64> {
        &self.cov_trans
    }

    /// The belief of `self · other` (first order): `R̄ = R̄1 R̄2`,
    /// `t̄ = R̄1 t̄2 + t̄1`, `Σ_R = Σ_R1 + R̄1 Σ_R2 R̄1ᵀ`,
    /// `Σ_t = Σ_t1 + R̄1 Σ_t2 R̄1ᵀ + [R̄1 t̄2]x Σ_R1 [R̄1 t̄2]xᵀ`.
    ///
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::{Isometry3, Matrix3, Vector3};
    /// use sigmatask::belief::PoseGaussian;
    /// let camera = PoseGaussian::new(Isometry3::translation(0.0, 0.0, 1.0), Matrix3::identity() * 1e-4, Matrix3::zeros()).unwrap();
    /// let part = PoseGaussian::exact(Isometry3::translation(0.5, 0.0, 0.0));
    /// let composed = camera.compose(&part);
    /// // A rotation error of the camera moves the part by its lever arm of 0.5 m.
    /// assert_relative_eq!(composed.cov_trans()[(1, 1)], 0.25e-4, epsilon = 1e-15);
    /// assert_relative_eq!(composed.mean().translation.vector, Vector3::new(0.5, 0.0, 1.0));
    /// ```
    pub fn compose(&self, other: &PoseGaussian) -> PoseGaussian {
        let (cov_rot2, lever) = self.rotated_terms(other);
        let cov_trans = self.cov_trans
            + self.rotate_cov(&other.cov_trans)
            + hat(&lever) * self.cov_rot * hat(&lever).transpose();
        PoseGaussian::from_parts(self.mean * other.mean, self.cov_rot + cov_rot2, cov_trans)
    }

    /// Like [`compose`](Self::compose), with the rotation covariance to
    /// fourth order (Barfoot & Furgale):
    /// `Σ_R = Σ1 + Σ2' + (1/12)(A1 Σ2' + Σ2' A1ᵀ + A2 Σ1 + Σ1 A2ᵀ) + (1/4)<<Σ1, Σ2'>>`,
    /// `A1 = <<Σ1>>`, `A2 = <<Σ2'>>`, `Σ2' = R̄1 Σ_R2 R̄1ᵀ`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3};
    /// use sigmatask::belief::PoseGaussian;
    /// let a = PoseGaussian::new(Isometry3::identity(), Matrix3::identity() * 0.06, Matrix3::zeros()).unwrap();
    /// let first = a.compose(&a).cov_rot()[(0, 0)];
    /// let fourth = a.compose_fourth_order(&a).cov_rot()[(0, 0)];
    /// assert!(fourth < first); // large rotations spread less than first order says
    /// ```
    pub fn compose_fourth_order(&self, other: &PoseGaussian) -> PoseGaussian {
        let first = self.compose(other);
        let (s2, _) = self.rotated_terms(other);
        let s1 = self.cov_rot;
        let (a1, a2) = (bracket(&s1), bracket(&s2));
        let fourth = (a1 * s2 + s2 * a1.transpose() + a2 * s1 + s1 * a2.transpose()) / 12.0
            + bracket2(&s1, &s2) / 4.0;
        PoseGaussian::from_parts(first.mean, first.cov_rot + fourth, first.cov_trans)
    }

    /// `R̄1 Σ_R2 R̄1ᵀ` and the lever arm `R̄1 t̄2`.
    fn rotated_terms(&self, other: &PoseGaussian) -> (Matrix3<f64>, Vector3<f64>) {
        (
            self.rotate_cov(&other.cov_rot),
            self.mean.rotation * other.mean.translation.vector,
        )
    }

    fn rotate_cov(&self, cov: &Matrix3<f64>) -> Matrix3<f64> {
        let r = self.mean.rotation.to_rotation_matrix();
        r.matrix() * cov * r.matrix().transpose()
    }

    /// The cross-covariance that [`compose`](Self::compose) drops, and how
    /// strong a correlation it is.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3};
    /// use sigmatask::belief::PoseGaussian;
    /// let a = PoseGaussian::new(Isometry3::identity(), Matrix3::identity() * 1e-4, Matrix3::zeros()).unwrap();
    /// let b = PoseGaussian::exact(Isometry3::translation(1.0, 0.0, 0.0));
    /// // All the translation uncertainty comes from the rotation: fully correlated.
    /// assert!((a.dropped_cross_covariance(&b).max_correlation - 1.0).abs() < 1e-9);
    /// ```
    pub fn dropped_cross_covariance(&self, other: &PoseGaussian) -> DroppedCrossCovariance {
        let (_, lever) = self.rotated_terms(other);
        let cross = -hat(&lever) * self.cov_rot;
        let composed = self.compose(other);
        let mut max_correlation: f64 = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                let denominator = (composed.cov_trans[(i, i)] * composed.cov_rot[(j, j)]).sqrt();
                if denominator > 0.0 {
                    max_correlation = max_correlation.max((cross[(i, j)] / denominator).abs());
                }
            }
        }
        DroppedCrossCovariance {
            cov_trans_rot: cross,
            max_correlation,
        }
    }

    /// The belief of the inverse pose: `R̄' = R̄ᵀ`, `t̄' = −R̄ᵀ t̄`,
    /// `Σ_R' = R̄ᵀ Σ_R R̄`, `Σ_t' = R̄ᵀ([t̄]x Σ_R [t̄]xᵀ + Σ_t) R̄`.
    ///
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::{Isometry3, Matrix3, Vector3};
    /// use sigmatask::belief::PoseGaussian;
    /// let mean = Isometry3::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.0, 0.0, 1.0));
    /// let belief = PoseGaussian::new(mean, Matrix3::identity() * 1e-4, Matrix3::identity() * 1e-6).unwrap();
    /// let twice = belief.inverse().inverse();
    /// assert_relative_eq!(twice.cov_rot(), belief.cov_rot(), epsilon = 1e-15);
    /// assert_relative_eq!(twice.mean().translation.vector, mean.translation.vector, epsilon = 1e-15);
    /// ```
    ///
    /// The decoupled inverse is not an involution on Σ_t: the inverse pose's
    /// translation is correlated with its rotation, the model drops that
    /// cross-covariance, and a second inversion adds the lever-arm term
    /// `[t̄]x Σ_R [t̄]xᵀ` again. [`PoseGaussianSe3`](super::PoseGaussianSe3)
    /// keeps the correlation and inverts exactly.
    pub fn inverse(&self) -> PoseGaussian {
        let rt = self.mean.rotation.inverse().to_rotation_matrix();
        let rt = rt.matrix();
        let t = hat(&self.mean.translation.vector);
        let cov_rot = rt * self.cov_rot * rt.transpose();
        let cov_trans = rt * (t * self.cov_rot * t.transpose() + self.cov_trans) * rt.transpose();
        PoseGaussian::from_parts(self.mean.inverse(), cov_rot, cov_trans)
    }

    /// Fuses several independent estimates of one pose: Gauss–Newton on
    /// `Σ_k ξ_kᵀ Σ_k⁻¹ ξ_k` with `ξ_k = log(R R_kᵀ)` and the SO(3) left
    /// Jacobian for the rotation, the information form for the
    /// translation. An estimate with a singular covariance is taken as
    /// exact along its null directions (a small regularisation, 1e-18,
    /// keeps the solve defined).
    ///
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::{Isometry3, Matrix3};
    /// use sigmatask::belief::PoseGaussian;
    /// let a = PoseGaussian::new(Isometry3::translation(0.0, 0.0, 0.0), Matrix3::identity() * 1e-4, Matrix3::identity() * 1e-6).unwrap();
    /// let b = PoseGaussian::new(Isometry3::translation(0.002, 0.0, 0.0), Matrix3::identity() * 1e-4, Matrix3::identity() * 1e-6).unwrap();
    /// let fused = PoseGaussian::fuse(&[a, b]).unwrap();
    /// assert_relative_eq!(fused.mean().translation.x, 0.001, epsilon = 1e-12);
    /// assert_relative_eq!(fused.cov_trans()[(0, 0)], 0.5e-6, epsilon = 1e-15);
    /// ```
    pub fn fuse(estimates: &[PoseGaussian]) -> Result<PoseGaussian, BeliefError> {
        let Some(first) = estimates.first() else {
            return Err(BeliefError::Empty {
                what: "estimates to fuse",
            });
        };
        let ridge = Matrix3::identity() * 1e-18;
        let invert = |m: &Matrix3<f64>| {
            (m + ridge).try_inverse().ok_or(BeliefError::Singular {
                what: "an estimate's covariance",
            })
        };
        // Translation: the information form.
        let mut information_t = Matrix3::zeros();
        let mut weighted_t = Vector3::zeros();
        for e in estimates {
            let inv = invert(&e.cov_trans)?;
            information_t += inv;
            weighted_t += inv * e.mean.translation.vector;
        }
        let cov_trans = invert(&information_t)?;
        let translation = cov_trans * weighted_t;
        // Rotation: Gauss–Newton from the first estimate.
        let inverses: Vec<Matrix3<f64>> = estimates
            .iter()
            .map(|e| invert(&e.cov_rot))
            .collect::<Result<_, _>>()?;
        let mut rotation = first.mean.rotation;
        let mut information_r = Matrix3::zeros();
        for _ in 0..50 {
            information_r = Matrix3::zeros();
            let mut gradient = Vector3::zeros();
            for (e, inv) in estimates.iter().zip(&inverses) {
                let error = log(&(rotation * e.mean.rotation.inverse()));
                let j = left_jacobian_inverse(&error);
                information_r += j.transpose() * inv * j;
                gradient += j.transpose() * inv * error;
            }
            let step = -invert(&information_r)? * gradient;
            rotation = exp(&step) * rotation;
            if step.norm() < 1e-12 {
                break;
            }
        }
        let cov_rot = invert(&information_r)?;
        Ok(PoseGaussian::from_parts(
            Isometry3::from_parts(Translation3::from(translation), rotation),
            cov_rot,
            cov_trans,
        ))
    }

    /// The same belief with its covariances along the part's own axes,
    /// `R̄ᵀ Σ R̄`: the frame in which the language's axes x … rz are read.
    /// The mean is unchanged.
    ///
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::{Isometry3, Matrix3, Vector3};
    /// use sigmatask::belief::PoseGaussian;
    /// // A part turned 90° about z: its own x is the world's y.
    /// let mean = Isometry3::new(Vector3::zeros(), Vector3::z() * std::f64::consts::FRAC_PI_2);
    /// let cov_trans = Matrix3::from_diagonal(&Vector3::new(1e-6, 4e-6, 0.0));
    /// let belief = PoseGaussian::new(mean, Matrix3::zeros(), cov_trans).unwrap();
    /// assert_relative_eq!(belief.in_part_frame().cov_trans()[(0, 0)], 4e-6, epsilon = 1e-18);
    /// ```
    pub fn in_part_frame(&self) -> PoseGaussian {
        let inverse = PoseGaussian {
            mean: Isometry3::from_parts(Translation3::identity(), self.mean.rotation.inverse()),
            cov_rot: Matrix3::zeros(),
            cov_trans: Matrix3::zeros(),
        };
        PoseGaussian::from_parts(
            self.mean,
            inverse.rotate_cov(&self.cov_rot),
            inverse.rotate_cov(&self.cov_trans),
        )
    }

    /// σ along each axis of the covariances as they are (call
    /// [`in_part_frame`](Self::in_part_frame) first for the part's axes).
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3};
    /// use sigmatask::belief::PoseGaussian;
    /// let belief = PoseGaussian::new(Isometry3::identity(), Matrix3::identity() * 4e-4, Matrix3::identity() * 1e-6).unwrap();
    /// let sigmas = belief.sigmas();
    /// assert!((sigmas.rot.x - 0.02).abs() < 1e-15 && (sigmas.trans.z - 1e-3).abs() < 1e-15);
    /// ```
    pub fn sigmas(&self) -> Sigmas {
        Sigmas {
            trans: self.cov_trans.diagonal().map(|v| v.max(0.0).sqrt()),
            rot: self.cov_rot.diagonal().map(|v| v.max(0.0).sqrt()),
        }
    }

    /// The uncertainty volume `√det Σ` of the 6×6 block-diagonal covariance
    /// (m³·rad³); independent of the frame the axes are taken in.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3};
    /// use sigmatask::belief::PoseGaussian;
    /// let belief = PoseGaussian::new(Isometry3::identity(), Matrix3::identity() * 1e-2, Matrix3::identity() * 1e-4).unwrap();
    /// assert!((belief.volume() - 1e-3 * 1e-6).abs() < 1e-20);
    /// ```
    pub fn volume(&self) -> f64 {
        (self.cov_rot.determinant().max(0.0) * self.cov_trans.determinant().max(0.0)).sqrt()
    }

    /// The marginal on the table plane: `(x, y, θ)` with θ the yaw of the
    /// mean about the world z axis, and the covariance of `(ξ_tx, ξ_ty, ξ_Rz)`
    /// (the yaw perturbation is the z part of the world-side rotation
    /// perturbation, to first order).
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3, Vector3};
    /// use sigmatask::belief::PoseGaussian;
    /// let mean = Isometry3::new(Vector3::new(0.3, 0.1, 0.05), Vector3::z() * 0.4);
    /// let belief = PoseGaussian::new(mean, Matrix3::identity() * 1e-4, Matrix3::identity() * 1e-6).unwrap();
    /// let planar = belief.planar();
    /// assert!((planar.mean().z - 0.4).abs() < 1e-12);
    /// assert_eq!(planar.cov()[(2, 2)], 1e-4);
    /// ```
    pub fn planar(&self) -> PlanarGaussian {
        let r = self.mean.rotation.to_rotation_matrix();
        let yaw = r[(1, 0)].atan2(r[(0, 0)]);
        let t = self.mean.translation.vector;
        let mut cov = Matrix3::zeros();
        cov.fixed_view_mut::<2, 2>(0, 0)
            .copy_from(&self.cov_trans.fixed_view::<2, 2>(0, 0));
        cov[(2, 2)] = self.cov_rot[(2, 2)];
        PlanarGaussian::from_parts(Vector3::new(t.x, t.y, yaw), cov)
    }

    /// The same belief about a pose expressed in another frame:
    /// `frame_from_pose = frame_from_reference · self`, the change of frame
    /// known exactly.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3, Vector3};
    /// use sigmatask::belief::PoseGaussian;
    /// let belief = PoseGaussian::new(Isometry3::identity(), Matrix3::zeros(), Matrix3::identity() * 1e-6).unwrap();
    /// let moved = belief.transformed(&Isometry3::translation(1.0, 0.0, 0.0));
    /// assert_eq!(moved.mean().translation.vector, Vector3::new(1.0, 0.0, 0.0));
    /// ```
    pub fn transformed(&self, frame_from_reference: &Isometry3<f64>) -> PoseGaussian {
        PoseGaussian::exact(*frame_from_reference).compose(self)
    }

    /// The world-side perturbation `(ξ_R, ξ_t)` that takes the mean to
    /// `pose`: `R = exp(ξ_R) R̄`, `t = t̄ + ξ_t`.
    ///
    /// ```
    /// use approx::assert_relative_eq;
    /// use nalgebra::{Isometry3, Vector3};
    /// use sigmatask::belief::PoseGaussian;
    /// let belief = PoseGaussian::exact(Isometry3::identity());
    /// let (rot, trans) = belief.perturbation_to(&Isometry3::new(Vector3::new(0.0, 0.1, 0.0), Vector3::z() * 0.2));
    /// assert_relative_eq!(rot, Vector3::z() * 0.2, epsilon = 1e-15);
    /// assert_relative_eq!(trans, Vector3::new(0.0, 0.1, 0.0));
    /// ```
    pub fn perturbation_to(&self, pose: &Isometry3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        left_perturbation(&self.mean, pose)
    }

    /// The normalised estimation error squared of `truth` under this belief,
    /// `ξᵀ Σ⁻¹ ξ` over the 6 perturbation coordinates, with its degrees of
    /// freedom (the rank of Σ: exact directions are left out). For an honest
    /// belief it averages its degrees of freedom.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3};
    /// use sigmatask::belief::PoseGaussian;
    /// let belief = PoseGaussian::new(Isometry3::identity(), Matrix3::identity() * 1e-4, Matrix3::identity() * 1e-6).unwrap();
    /// let (nees, dof) = belief.nees(&Isometry3::translation(1e-3, 0.0, 0.0));
    /// assert!((nees - 1.0).abs() < 1e-9);
    /// assert_eq!(dof, 6);
    /// ```
    pub fn nees(&self, truth: &Isometry3<f64>) -> (f64, usize) {
        let (rot, trans) = self.perturbation_to(truth);
        let (a, da) = mahalanobis_pseudo(&self.cov_rot, &rot);
        let (b, db) = mahalanobis_pseudo(&self.cov_trans, &trans);
        (a + b, da + db)
    }

    /// The pose `exp(ξ_R) R̄`, `t̄ + ξ_t` for a given perturbation.
    pub(crate) fn perturbed(&self, rot: &Vector3<f64>, trans: &Vector3<f64>) -> Isometry3<f64> {
        left_perturbed(&self.mean, rot, trans)
    }

    /// The mean rotation.
    pub(crate) fn mean_rotation(&self) -> UnitQuaternion<f64> {
        self.mean.rotation
    }
}

/// `xᵀ Σ⁺ x` on the range of Σ and the rank, eigenvalues below 1e-12 of
/// the largest counting as zero.
fn mahalanobis_pseudo(cov: &Matrix3<f64>, x: &Vector3<f64>) -> (f64, usize) {
    let eigen = nalgebra::SymmetricEigen::new(*cov);
    let largest = eigen.eigenvalues.amax();
    let mut total = 0.0;
    let mut rank = 0;
    for (i, lambda) in eigen.eigenvalues.iter().enumerate() {
        if largest > 0.0 && *lambda > 1e-12 * largest {
            let component = eigen.eigenvectors.column(i).dot(x);
            total += component * component / lambda;
            rank += 1;
        }
    }
    (total, rank)
}

/// `pose` moved by the left perturbation `(ξ_R, ξ_t)` of the belief
/// convention: `exp(ξ_R) R`, `t + ξ_t`.
///
/// ```
/// use nalgebra::{Isometry3, Vector3};
/// use sigmatask::belief::left_perturbed;
/// let p = left_perturbed(&Isometry3::identity(), &Vector3::z(), &Vector3::x());
/// assert_eq!(p.translation.vector, Vector3::x());
/// assert!((p.rotation.angle() - 1.0).abs() < 1e-12);
/// ```
pub fn left_perturbed(
    pose: &Isometry3<f64>,
    rot: &Vector3<f64>,
    trans: &Vector3<f64>,
) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + trans),
        exp(rot) * pose.rotation,
    )
}

/// The inverse of [`left_perturbed`]: the left perturbation `(ξ_R, ξ_t)`
/// that takes `from` to `to`, `ξ_R = log(R_to R_fromᵀ)`, `ξ_t = t_to −
/// t_from`. The one place it is derived.
///
/// ```
/// use nalgebra::{Isometry3, Vector3};
/// use sigmatask::belief::{left_perturbation, left_perturbed};
/// let from = Isometry3::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.3, -0.2, 1.0));
/// let (rot, trans) = (Vector3::new(0.01, 0.02, -0.03), Vector3::new(1e-3, 0.0, 2e-3));
/// let (r, t) = left_perturbation(&from, &left_perturbed(&from, &rot, &trans));
/// assert!((r - rot).norm() < 1e-12 && (t - trans).norm() < 1e-15);
/// ```
pub fn left_perturbation(
    from: &Isometry3<f64>,
    to: &Isometry3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    (
        log(&(to.rotation * from.rotation.inverse())),
        to.translation.vector - from.translation.vector,
    )
}
