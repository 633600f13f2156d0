//! Hand-eye calibration against Monte Carlo: over 500 repetitions of 30
//! random pairs, the spread of the estimates is the covariance the solver
//! predicts, and the refinement beats its Park–Martin start.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use sigmatask::belief::so3::log;
use sigmatask::estimate::handeye::{HandEyeNoise, Station, calibrate};

fn draw(rng: &mut StdRng, cov: &Matrix3<f64>) -> Vector3<f64> {
    let l = cov.cholesky().expect("PD").l();
    l * Vector3::new(
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    )
}

fn perturbed(
    rng: &mut StdRng,
    pose: &Isometry3<f64>,
    rot: &Matrix3<f64>,
    trans: &Matrix3<f64>,
) -> Isometry3<f64> {
    let r = draw(rng, rot);
    let t = draw(rng, trans);
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + t),
        UnitQuaternion::from_scaled_axis(r) * pose.rotation,
    )
}

/// The built-in cell's numbers: robot 0.3 mm / 0.5 mrad, a camera 1 m off
/// seeing the pattern with 0.4 mm lateral, 1.6 mm depth and 5 mrad noise.
fn noise() -> HandEyeNoise {
    HandEyeNoise {
        robot_rot: Matrix3::identity() * 0.0005f64.powi(2),
        robot_trans: Matrix3::identity() * 0.0003f64.powi(2),
        camera_rot: Matrix3::from_diagonal(&Vector3::new(25e-6, 25e-6, 9e-6)),
        camera_trans: Matrix3::from_diagonal(&Vector3::new(1.6e-7, 1.6e-7, 2.56e-6)),
    }
}

fn truth() -> (Isometry3<f64>, Isometry3<f64>) {
    (
        Isometry3::from_parts(
            Translation3::new(0.7, 0.0, 0.7),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                0.3826834, 0.0, -0.9238795, 0.0,
            )),
        ),
        Isometry3::translation(0.0, 0.0, 0.1),
    )
}

fn stations(rng: &mut StdRng, pairs: usize) -> Vec<Station> {
    let (x, y) = truth();
    let n = noise();
    (0..2 * pairs)
        .map(|_| {
            let position = Vector3::new(
                rng.random_range(0.3..0.6),
                rng.random_range(-0.2..0.2),
                rng.random_range(0.2..0.45),
            );
            let tilt = Vector3::new(
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                rng.random_range(-1.5..1.5),
            );
            let g = Isometry3::from_parts(
                Translation3::from(position),
                UnitQuaternion::from_scaled_axis(tilt)
                    * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            );
            let c = x.inverse() * g * y;
            Station {
                base_from_gripper: perturbed(rng, &g, &n.robot_rot, &n.robot_trans),
                camera_from_pattern: perturbed(rng, &c, &n.camera_rot, &n.camera_trans),
            }
        })
        .collect()
}

fn relative_frobenius(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

#[test]
fn predicted_covariance_matches_the_spread_of_the_estimates() {
    let (x, _) = truth();
    let mut rng = StdRng::seed_from_u64(42);
    let reps = 500;
    let (mut predicted_rot, mut predicted_trans) = (Matrix3::zeros(), Matrix3::zeros());
    let (mut empirical_rot, mut empirical_trans) = (Matrix3::zeros(), Matrix3::zeros());
    let (mut refined_sq, mut initial_sq) = (0.0, 0.0);
    let mut cost = 0.0;
    for _ in 0..reps {
        let solved = calibrate(&stations(&mut rng, 30), &noise()).expect("calibrates");
        let g = &solved.base_from_camera;
        predicted_rot += g.cov_rot() / reps as f64;
        predicted_trans += g.cov_trans() / reps as f64;
        // Errors as left perturbations of the truth.
        let dr = log(&(g.mean().rotation * x.rotation.inverse()));
        let dt = g.mean().translation.vector - x.translation.vector;
        empirical_rot += dr * dr.transpose() / reps as f64;
        empirical_trans += dt * dt.transpose() / reps as f64;
        refined_sq += dt.norm_squared() + dr.norm_squared();
        let ir = log(&(solved.initial.rotation * x.rotation.inverse()));
        let it = solved.initial.translation.vector - x.translation.vector;
        initial_sq += it.norm_squared() + ir.norm_squared();
        cost += solved.normalized_cost / reps as f64;
    }
    let rot = relative_frobenius(&empirical_rot, &predicted_rot);
    let trans = relative_frobenius(&empirical_trans, &predicted_trans);
    println!(
        "hand-eye over {reps} × 30 pairs: Σ_R {:.1} %, Σ_t {:.1} % (relative Frobenius); σ_t predicted {:.3} mm; RMS error refined {:.3e}, Park–Martin {:.3e}; normalised cost {cost:.3}",
        rot * 100.0,
        trans * 100.0,
        predicted_trans.trace().sqrt() * 1e3,
        (refined_sq / reps as f64).sqrt(),
        (initial_sq / reps as f64).sqrt(),
    );
    assert!(rot < 0.15, "rotation covariance off by {rot}");
    assert!(trans < 0.15, "translation covariance off by {trans}");
    assert!(
        refined_sq < initial_sq,
        "the refinement must beat its start"
    );
    assert!((cost - 1.0).abs() < 0.1, "normalised cost {cost}");
}
