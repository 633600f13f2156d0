//! The belief of where a held part's feature lies relative to the target's
//! feature: `target_from_moving = target_from_base · base_from_moving`, then
//! the feature point, projected onto the target feature's plane (the
//! target's xy; its axis is the target's z).
//!
//! The propagation runs in the coupled SE(3) model: two parts half a metre
//! from the base share most of their translation error through their
//! rotations' lever arms, and the decoupled model, which drops that
//! correlation at the inverse, overstates the relative uncertainty several
//! times over (measured: 540 % in `tests/search.rs`).

use crate::belief::so3::hat;
use crate::belief::{PoseGaussian, PoseGaussianSe3};
use nalgebra::{Matrix2, Matrix3x6, Vector2, Vector3};
use serde::Serialize;

/// The offset of the moving feature from the target feature in the
/// target's xy plane, and the rotation about the target's z.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlanarOffset {
    /// Mean offset (m), target axes.
    pub mean: Vector2<f64>,
    /// Its covariance (m²).
    pub cov: Matrix2<f64>,
    /// Mean offset along the target's z (m): how far above the target feature.
    pub height: f64,
    /// σ of the rotation about the target's z (rad).
    pub sigma_about_axis: f64,
}

/// The offset belief of `moving_feature` (a point in the moving part's
/// frame) from `target_feature` (a point in the target's frame), given both
/// parts' beliefs in one reference frame. With the relative pose
/// `exp([ρ; φ]^) T̄` the point `q = T p` has covariance `J Σ Jᵀ`,
/// `J = [I, −[q̄]x]`.
///
/// ```
/// use nalgebra::{Isometry3, Matrix3, Vector3};
/// use sigmatask::belief::PoseGaussian;
/// use sigmatask::search::relative::feature_offset;
/// let target = PoseGaussian::exact(Isometry3::identity());
/// let moving = PoseGaussian::new(Isometry3::translation(0.001, 0.0, 0.2), Matrix3::zeros(), Matrix3::identity() * 1e-6).unwrap();
/// let offset = feature_offset(&target, &moving, &Vector3::zeros(), &Vector3::zeros());
/// assert!((offset.mean.x - 0.001).abs() < 1e-12 && (offset.cov[(0, 0)] - 1e-6).abs() < 1e-18);
/// ```
pub fn feature_offset(
    target: &PoseGaussian,
    moving: &PoseGaussian,
    target_feature: &Vector3<f64>,
    moving_feature: &Vector3<f64>,
) -> PlanarOffset {
    let relative = PoseGaussianSe3::from_decoupled(target)
        .inverse()
        .compose(&PoseGaussianSe3::from_decoupled(moving));
    let point = relative.mean() * nalgebra::Point3::from(*moving_feature);
    let mut jacobian = Matrix3x6::zeros();
    jacobian
        .fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&nalgebra::Matrix3::identity());
    jacobian
        .fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-hat(&point.coords)));
    let cov = jacobian * relative.cov() * jacobian.transpose();
    let d = point.coords - target_feature;
    PlanarOffset {
        mean: Vector2::new(d.x, d.y),
        cov: cov.fixed_view::<2, 2>(0, 0).into_owned(),
        height: d.z,
        sigma_about_axis: relative.cov()[(5, 5)].max(0.0).sqrt(),
    }
}
