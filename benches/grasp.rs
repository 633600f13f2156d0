//! Benchmarks of the grasp filter (divan), on the box and on a hexagonal
//! footprint. Run: `cargo bench --bench grasp`.
//! `one_core` pins rayon to one thread (the target: 10 000
//! particles in ≤ 20 ms on one core); `all_cores` uses every core.

use divan::{Bencher, black_box};
use nalgebra::{Isometry3, Matrix3, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use sigmatask::belief::{Particles, PoseGaussian};
use sigmatask::estimate::grasp::{SqueezeModel, update};

fn main() {
    divan::main();
}

/// A located box in the gripper frame: the camera's 1.7 mm / 0.25° (and
/// a 3° yaw spread, so some particles turn a lot).
fn prior(n: usize) -> Particles {
    PoseGaussian::new(
        Isometry3::translation(0.0, 0.0, -0.018),
        Matrix3::from_diagonal(&Vector3::new(2e-5, 2e-5, 3e-3)),
        Matrix3::from_diagonal(&Vector3::new(3e-6, 2e-6, 2e-6)),
    )
    .expect("valid")
    .sample(n, &mut StdRng::seed_from_u64(1))
}

fn model() -> SqueezeModel {
    SqueezeModel::new(0.02, 0.05, 0.02, 0.8)
}

#[divan::bench(args = [1_000, 10_000, 100_000])]
fn one_core(bencher: Bencher, n: usize) {
    let particles = prior(n);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    bencher.bench(|| pool.install(|| update(black_box(&particles), &model(), 0.01996, 0.5e-3, 3)));
}

#[divan::bench(args = [1_000, 10_000, 100_000])]
fn all_cores(bencher: Bencher, n: usize) {
    let particles = prior(n);
    bencher.bench(|| update(black_box(&particles), &model(), 0.01996, 0.5e-3, 3));
}

/// A hexagonal footprint 40 mm across flats (issue #19's part), through
/// the polygon model: 10 000 particles on one core.
#[divan::bench(args = [10_000])]
fn one_core_hexagon(bencher: Bencher, n: usize) {
    let r = 0.020 / (std::f64::consts::PI / 6.0).cos();
    let hexagon: Vec<nalgebra::Vector2<f64>> = (0..6)
        .map(|k| {
            let a = std::f64::consts::PI / 3.0 * k as f64;
            nalgebra::Vector2::new(r * a.cos(), r * a.sin())
        })
        .collect();
    let model = SqueezeModel::polygon(&hexagon, 0.02, 0.8).expect("convex");
    let particles = prior(n);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    bencher.bench(|| pool.install(|| update(black_box(&particles), &model, 0.03996, 0.5e-3, 3)));
}
