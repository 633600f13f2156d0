//! Hand-eye calibration of a fixed camera, `A X = X B`, with the
//! covariance of `X` (after Nguyen & Pham 2018).
//!
//! The gripper carries a pattern; at station `i` the robot reports
//! `G_i = base_from_gripper` and the camera sees `C_i = camera_from_pattern`.
//! With `X = base_from_camera` and `Y = gripper_from_pattern` unknown,
//! `G_i Y = X C_i`, so for a pair of stations `A = G_i G_j⁻¹` (robot) and
//! `B = C_i C_j⁻¹` (camera) satisfy `A X = X B`. Pairs are disjoint
//! (stations 0–1, 2–3, …) so that their errors are independent.
//!
//! 1. **Initial guess** (Park & Martin): `M = Σ β αᵀ`, `R_X = (MᵀM)^(-½) Mᵀ`
//!    with `α = log R_A`, `β = log R_B`; `t_X` by least squares on
//!    `(R_A − I) t_X = R_X t_B − t_A`.
//! 2. **Errors in variables.** Each pair's residual `r = (log(R_A R_X R_Bᵀ
//!    R_Xᵀ), R_A t_X + t_A − R_X t_B − t_X)` depends on the four measured
//!    poses, whose errors (robot and camera noise, left perturbations) are
//!    known. In the Gauss–Helmert model the true poses are nuisance
//!    parameters; eliminating them by the Schur complement of the normal
//!    equations leaves, for the linearised model, the weighted problem
//!    `min Σ rᵀ S⁻¹ r` with `S = J_ε Σ_ε J_εᵀ` (the pair's residual
//!    covariance through the Jacobian `J_ε` of `r` in the 24 measurement
//!    errors). It is solved by Gauss–Newton on `X` (left perturbation,
//!    `S` re-linearised each iteration), and `Σ_X = (Σ J_Xᵀ S⁻¹ J_X)⁻¹`.
//!    Rotation and translation are estimated jointly; the result is the
//!    decoupled Gaussian of the belief module (the 3 × 3 blocks of `Σ_X`).

use crate::belief::so3::log;
use crate::belief::{CorrelatedPose, PoseGaussian, left_perturbed};
use nalgebra::{Isometry3, Matrix3, Matrix6, SMatrix, SVector, Translation3, Vector3, Vector6};

/// One station: what the robot reported and what the camera saw.
pub use crate::model::Station;

/// The measurement noise, as left-perturbation covariances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandEyeNoise {
    /// Robot orientation error (rad², base frame).
    pub robot_rot: Matrix3<f64>,
    /// Robot position error (m², base frame).
    pub robot_trans: Matrix3<f64>,
    /// Camera's pattern orientation error (rad², camera frame).
    pub camera_rot: Matrix3<f64>,
    /// Camera's pattern position error (m², camera frame).
    pub camera_trans: Matrix3<f64>,
}

/// Why the calibration cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HandEyeError {
    /// Too few pairs.
    #[error("hand-eye calibration needs at least 3 pairs of stations, got {0}")]
    TooFewPairs(usize),
    /// A station holds NaN or infinity.
    #[error("station {0} is not finite")]
    NotFinite(usize),
    /// The rotations do not constrain `X`.
    #[error(
        "the robot's rotations between stations are all about one axis (spread {spread:.1e}): turn about at least two axes"
    )]
    OneAxis {
        /// Second-largest over largest eigenvalue of the axes' scatter.
        spread: f64,
    },
    /// The normal equations are singular.
    #[error("the stations do not determine the camera pose (singular normal equations)")]
    Singular,
}

/// The calibration and how it was reached.
#[derive(Debug, Clone, PartialEq)]
pub struct HandEye {
    /// `base_from_camera` with its covariance, decoupled.
    pub base_from_camera: PoseGaussian,
    /// The same with the rotation–translation cross-covariance, which is
    /// strong: the stations fix where the workspace is better than the
    /// camera's rotation and position apart.
    pub full: CorrelatedPose,
    /// The Park–Martin initial guess.
    pub initial: Isometry3<f64>,
    /// Gauss–Newton iterations.
    pub iterations: usize,
    /// The pairs used.
    pub pairs: usize,
    /// `Σ rᵀ S⁻¹ r / (6·pairs − 6)`: about 1 when the noise model is right.
    pub normalized_cost: f64,
}

fn perturb(pose: &Isometry3<f64>, e: &[f64]) -> Isometry3<f64> {
    left_perturbed(
        pose,
        &Vector3::new(e[0], e[1], e[2]),
        &Vector3::new(e[3], e[4], e[5]),
    )
}

/// The residual of one pair for `X`, with the four poses `[G_i, G_j, C_i, C_j]`.
fn residual(x: &Isometry3<f64>, poses: &[Isometry3<f64>; 4]) -> Vector6<f64> {
    let a = poses[0] * poses[1].inverse();
    let b = poses[2] * poses[3].inverse();
    let rot = log(&(a.rotation * x.rotation * b.rotation.inverse() * x.rotation.inverse()));
    let trans = a.rotation * x.translation.vector + a.translation.vector
        - x.rotation * b.translation.vector
        - x.translation.vector;
    Vector6::new(rot.x, rot.y, rot.z, trans.x, trans.y, trans.z)
}

const STEP: f64 = 1e-7;

/// `∂r/∂X` (left perturbation of X), by central differences.
fn jacobian_x(x: &Isometry3<f64>, poses: &[Isometry3<f64>; 4]) -> Matrix6<f64> {
    let mut j = Matrix6::zeros();
    for k in 0..6 {
        let mut e = [0.0; 6];
        e[k] = STEP;
        let plus = residual(&perturb(x, &e), poses);
        e[k] = -STEP;
        let minus = residual(&perturb(x, &e), poses);
        j.set_column(k, &((plus - minus) / (2.0 * STEP)));
    }
    j
}

/// The residual's covariance through the 24 measurement errors.
fn residual_cov(
    x: &Isometry3<f64>,
    poses: &[Isometry3<f64>; 4],
    noise: &SMatrix<f64, 24, 24>,
) -> Matrix6<f64> {
    let mut j = SMatrix::<f64, 6, 24>::zeros();
    for pose in 0..4 {
        for k in 0..6 {
            let mut e = [0.0; 6];
            e[k] = STEP;
            let mut p = *poses;
            p[pose] = perturb(&poses[pose], &e);
            let plus = residual(x, &p);
            e[k] = -STEP;
            p[pose] = perturb(&poses[pose], &e);
            let minus = residual(x, &p);
            j.set_column(pose * 6 + k, &((plus - minus) / (2.0 * STEP)));
        }
    }
    j * noise * j.transpose()
}

fn block(rot: &Matrix3<f64>, trans: &Matrix3<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(rot);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(trans);
    m
}

/// The Park–Martin rotation and the least-squares translation.
fn park_martin(pairs: &[[Isometry3<f64>; 4]]) -> Result<Isometry3<f64>, HandEyeError> {
    let mut m = Matrix3::zeros();
    let mut scatter = Matrix3::zeros();
    for p in pairs {
        let a = p[0] * p[1].inverse();
        let b = p[2] * p[3].inverse();
        let (alpha, beta) = (log(&a.rotation), log(&b.rotation));
        // Near π the axis of log is ill-defined; such pairs are left out.
        if alpha.norm() > 3.0 || beta.norm() > 3.0 {
            continue;
        }
        m += beta * alpha.transpose();
        if alpha.norm() > 1e-9 {
            let u = alpha.normalize();
            scatter += u * u.transpose();
        }
    }
    let eigen = scatter.symmetric_eigen();
    let mut values: Vec<f64> = eigen.eigenvalues.iter().copied().collect();
    values.sort_by(|a, b| b.total_cmp(a));
    let spread = if values[0] > 0.0 {
        values[1] / values[0]
    } else {
        0.0
    };
    if spread < 1e-3 {
        return Err(HandEyeError::OneAxis { spread });
    }
    // R = (MᵀM)^(-1/2) Mᵀ, through the eigen-decomposition of MᵀM.
    let mtm = (m.transpose() * m).symmetric_eigen();
    if mtm.eigenvalues.min() <= 1e-18 {
        return Err(HandEyeError::Singular);
    }
    let inv_sqrt = mtm.eigenvectors
        * Matrix3::from_diagonal(&mtm.eigenvalues.map(|v| 1.0 / v.sqrt()))
        * mtm.eigenvectors.transpose();
    let r = inv_sqrt * m.transpose();
    let rotation = crate::belief::so3::nearest_rotation(&r).ok_or(HandEyeError::Singular)?;
    let (mut lhs, mut rhs) = (Matrix3::zeros(), Vector3::zeros());
    for p in pairs {
        let a = p[0] * p[1].inverse();
        let b = p[2] * p[3].inverse();
        let c = a.rotation.to_rotation_matrix().into_inner() - Matrix3::identity();
        lhs += c.transpose() * c;
        rhs += c.transpose() * (rotation * b.translation.vector - a.translation.vector);
    }
    let t = lhs.try_inverse().ok_or(HandEyeError::Singular)? * rhs;
    Ok(Isometry3::from_parts(Translation3::from(t), rotation))
}

/// Solves `A X = X B` for `X = base_from_camera` with its covariance, from
/// stations taken in disjoint pairs.
///
/// ```
/// use nalgebra::{Isometry3, Matrix3, Vector3};
/// use sigmatask::estimate::handeye::{calibrate, HandEyeNoise, Station};
/// let x = Isometry3::new(Vector3::new(0.7, 0.0, 0.7), Vector3::new(0.0, -2.3, 0.0));
/// let y = Isometry3::translation(0.0, 0.0, 0.1);
/// let stations: Vec<Station> = (0..12).map(|i| {
///     let f = i as f64;
///     let g = Isometry3::new(Vector3::new(0.4, 0.02 * f, 0.3), Vector3::new(0.3 * (f * 1.3).sin(), 0.4 * (f * 0.7).cos(), 0.2 * f));
///     Station { base_from_gripper: g, camera_from_pattern: x.inverse() * g * y }
/// }).collect();
/// let noise = HandEyeNoise { robot_rot: Matrix3::identity() * 1e-8, robot_trans: Matrix3::identity() * 1e-8,
///     camera_rot: Matrix3::identity() * 1e-6, camera_trans: Matrix3::identity() * 1e-7 };
/// let solved = calibrate(&stations, &noise).unwrap();
/// let error = solved.base_from_camera.mean().inverse() * x;
/// assert!(error.translation.vector.norm() < 1e-9 && error.rotation.angle() < 1e-9);
/// ```
pub fn calibrate(stations: &[Station], noise: &HandEyeNoise) -> Result<HandEye, HandEyeError> {
    for (i, s) in stations.iter().enumerate() {
        let finite = |p: &Isometry3<f64>| {
            p.translation.vector.iter().all(|v| v.is_finite())
                && p.rotation.coords.iter().all(|v| v.is_finite())
        };
        if !finite(&s.base_from_gripper) || !finite(&s.camera_from_pattern) {
            return Err(HandEyeError::NotFinite(i));
        }
    }
    let pairs: Vec<[Isometry3<f64>; 4]> = stations
        .chunks_exact(2)
        .map(|s| {
            [
                s[0].base_from_gripper,
                s[1].base_from_gripper,
                s[0].camera_from_pattern,
                s[1].camera_from_pattern,
            ]
        })
        .collect();
    if pairs.len() < 3 {
        return Err(HandEyeError::TooFewPairs(pairs.len()));
    }
    let initial = park_martin(&pairs)?;
    let robot = block(&noise.robot_rot, &noise.robot_trans);
    let camera = block(&noise.camera_rot, &noise.camera_trans);
    let mut measurement = SMatrix::<f64, 24, 24>::zeros();
    for (k, b) in [robot, robot, camera, camera].iter().enumerate() {
        measurement
            .fixed_view_mut::<6, 6>(6 * k, 6 * k)
            .copy_from(b);
    }
    let mut x = initial;
    let mut iterations = 0;
    let mut information = Matrix6::zeros();
    let mut cost = 0.0;
    let mut weights: Vec<Matrix6<f64>> = Vec::with_capacity(pairs.len());
    for iteration in 0..30 {
        iterations = iteration + 1;
        // S depends on X only through the lever arms: re-linearised on the
        // first two iterations (from the initial guess, then from one step
        // away from it) and kept once X has settled.
        if iteration < 2 {
            weights.clear();
            for p in &pairs {
                let s = residual_cov(&x, p, &measurement);
                weights.push(
                    s.try_inverse()
                        .or_else(|| (s + Matrix6::identity() * 1e-18).try_inverse())
                        .ok_or(HandEyeError::Singular)?,
                );
            }
        }
        let (mut h, mut g) = (Matrix6::zeros(), Vector6::zeros());
        cost = 0.0;
        for (p, w) in pairs.iter().zip(&weights) {
            let r = residual(&x, p);
            let j = jacobian_x(&x, p);
            h += j.transpose() * w * j;
            g += j.transpose() * w * r;
            cost += (r.transpose() * w * r)[0];
        }
        information = h;
        let step: SVector<f64, 6> = -h.try_inverse().ok_or(HandEyeError::Singular)? * g;
        x = perturb(&x, step.as_slice());
        // 1e-11 rad or m: four orders below any noise a cell has.
        if step.norm() < 1e-11 {
            break;
        }
    }
    let cov = information.try_inverse().ok_or(HandEyeError::Singular)?;
    let cov = (cov + cov.transpose()) / 2.0;
    let full = CorrelatedPose::new(x, cov).map_err(|_| HandEyeError::Singular)?;
    let base_from_camera = full.marginal();
    let dof = (6 * pairs.len()).saturating_sub(6).max(1) as f64;
    Ok(HandEye {
        base_from_camera,
        full,
        initial,
        iterations,
        pairs: pairs.len(),
        normalized_cost: cost / dof,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motions_that_turn_the_other_way_are_refused_not_looped_on() {
        // Camera motions that undo the robot's (β = −α): M is negative
        // definite, its nearest "rotation" a reflection. Found by fuzzing:
        // nalgebra's unbounded iteration never returned on it.
        let pairs: Vec<[Isometry3<f64>; 4]> = [Vector3::x(), Vector3::y(), Vector3::z()]
            .iter()
            .map(|axis| {
                let r = Isometry3::new(Vector3::zeros(), axis * 0.5);
                [r, Isometry3::identity(), r.inverse(), Isometry3::identity()]
            })
            .collect();
        assert_eq!(park_martin(&pairs), Err(HandEyeError::Singular));
    }

    fn stations_about(axis: Vector3<f64>) -> Vec<Station> {
        let x = Isometry3::new(Vector3::new(0.7, 0.0, 0.7), Vector3::new(0.0, -2.3, 0.0));
        (0..10)
            .map(|i| {
                let g = Isometry3::new(Vector3::new(0.4, 0.0, 0.3), axis * (0.2 * i as f64));
                Station {
                    base_from_gripper: g,
                    camera_from_pattern: x.inverse() * g,
                }
            })
            .collect()
    }

    fn noise() -> HandEyeNoise {
        HandEyeNoise {
            robot_rot: Matrix3::identity() * 1e-8,
            robot_trans: Matrix3::identity() * 1e-8,
            camera_rot: Matrix3::identity() * 1e-6,
            camera_trans: Matrix3::identity() * 1e-7,
        }
    }

    #[test]
    fn degenerate_data_is_a_clear_error() {
        let one_axis = calibrate(&stations_about(Vector3::z()), &noise());
        assert!(
            matches!(one_axis, Err(HandEyeError::OneAxis { .. })),
            "{one_axis:?}"
        );
        let few = calibrate(&stations_about(Vector3::z())[..4], &noise());
        assert_eq!(few, Err(HandEyeError::TooFewPairs(2)));
        let mut bad = stations_about(Vector3::new(0.3, 0.5, 1.0).normalize());
        bad[3].camera_from_pattern.translation.x = f64::NAN;
        assert_eq!(calibrate(&bad, &noise()), Err(HandEyeError::NotFinite(3)));
        assert!(
            HandEyeError::TooFewPairs(2)
                .to_string()
                .contains("at least 3 pairs")
        );
    }
}
