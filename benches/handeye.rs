//! Benchmark of the hand-eye calibration (divan). Run:
//! `cargo bench --bench handeye` (target: 30 pairs in ≤ 5 ms).

use divan::{Bencher, black_box};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use sigmatask::estimate::handeye::{HandEyeNoise, Station, calibrate};

fn main() {
    divan::main();
}

fn stations(pairs: usize) -> Vec<Station> {
    let x = Isometry3::from_parts(
        Translation3::new(0.7, 0.0, 0.7),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -2.356),
    );
    let y = Isometry3::translation(0.0, 0.0, 0.1);
    (0..2 * pairs)
        .map(|i| {
            let f = i as f64;
            let g = Isometry3::new(
                Vector3::new(0.4 + 0.01 * (f * 0.9).sin(), 0.1 * (f * 0.4).cos(), 0.3),
                Vector3::new(
                    0.4 * (f * 1.3).sin(),
                    0.4 * (f * 0.7).cos(),
                    0.3 * (f * 0.5).sin(),
                ),
            );
            // A small deterministic error so the solver has work to do.
            let seen =
                x.inverse() * g * y * Isometry3::translation(1e-4 * (f * 2.1).sin(), 0.0, 0.0);
            Station {
                base_from_gripper: g,
                camera_from_pattern: seen,
            }
        })
        .collect()
}

#[divan::bench(args = [10, 30])]
fn calibrate_pairs(bencher: Bencher, pairs: usize) {
    let data = stations(pairs);
    let noise = HandEyeNoise {
        robot_rot: Matrix3::identity() * 2.5e-7,
        robot_trans: Matrix3::identity() * 9e-8,
        camera_rot: Matrix3::identity() * 2.5e-5,
        camera_trans: Matrix3::from_diagonal(&Vector3::new(1.6e-7, 1.6e-7, 2.56e-6)),
    };
    bencher.bench(|| calibrate(black_box(&data), &noise));
}
