//! Benchmarks of the point-cloud pose estimate (divan). Run:
//! `cargo bench --bench perception`.

use divan::{Bencher, black_box};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use sigmatask::estimate::camera::{CameraModel, register, uncertainty};

fn main() {
    divan::main();
}

const HALF: Vector3<f64> = Vector3::new(0.01, 0.025, 0.055);

/// About 1 000 points on three faces of a 20 × 50 × 110 mm box 0.7 m away,
/// as the sim cell's camera sees one.
fn cloud() -> (Vec<Point3<f64>>, Isometry3<f64>) {
    let truth = Isometry3::new(Vector3::new(0.02, -0.01, 0.7), Vector3::new(0.6, 0.3, 0.2));
    let mut points = Vec::new();
    for i in 0..18 {
        for j in 0..18 {
            let (a, b) = (i as f64 / 17.0 * 2.0 - 1.0, j as f64 / 17.0 * 2.0 - 1.0);
            for q in [
                Vector3::new(-HALF.x, a * HALF.y, b * HALF.z),
                Vector3::new(a * HALF.x, -HALF.y, b * HALF.z),
                Vector3::new(a * HALF.x, b * HALF.y, HALF.z),
            ] {
                points.push(truth * Point3::from(q));
            }
        }
    }
    (points, truth)
}

#[divan::bench]
fn registration(bencher: Bencher) {
    let (points, truth) = cloud();
    let start = Isometry3::new(
        truth.translation.vector + Vector3::new(0.002, -0.001, 0.003),
        truth.rotation.scaled_axis() + Vector3::new(0.02, -0.01, 0.03),
    );
    bencher.bench(|| register(black_box(&points), &HALF, &start));
}

#[divan::bench(args = [200])]
fn locate_uncertainty(bencher: Bencher, samples: usize) {
    let (points, truth) = cloud();
    let camera = CameraModel {
        focal: [1000.0; 2],
        principal: [640.0, 512.0],
        focal_sigma: [2.0; 2],
        principal_sigma: [1.5; 2],
        depth_sigma: 5e-4,
    };
    bencher.bench(|| {
        let mut rng = StdRng::seed_from_u64(1);
        uncertainty(
            black_box(&points),
            &HALF,
            &truth,
            &camera,
            samples,
            &mut rng,
        )
    });
}
