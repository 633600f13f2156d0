//! Benchmark of touch localization (divan): six touches on three faces of
//! a 60 × 40 × 30 mm box, σ_p 10 µm, from a 5 mm / 5° prior, the Scaling
//! Series and its polish into 2 000 posterior particles. Run
//! `cargo bench --bench touch` (target ≤ 200 ms on one core:
//! `RAYON_NUM_THREADS=1`).

use divan::{Bencher, black_box};
use nalgebra::{Isometry3, Matrix6, Point3, Translation3, Unit, UnitQuaternion, Vector3, Vector6};
use rand::SeedableRng;
use rand::rngs::StdRng;
use sigmatask::belief::CorrelatedPose;
use sigmatask::estimate::touch::{ProximityModel, ScalingSeries, TouchReading, localize};

fn main() {
    divan::main();
}

fn scene() -> (CorrelatedPose, Vec<TouchReading>, ProximityModel) {
    let model = ProximityModel {
        half_extents: Vector3::new(0.03, 0.02, 0.015),
        tip_radius: 0.003,
        sigma_position: 1e-5,
        sigma_normal: 0.1,
        outlier_distance: 5.0,
    };
    let truth = Isometry3::from_parts(
        Translation3::new(0.5, 0.1, 0.015),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
    );
    // 3-2-1: three on the top, two on the +x side, one on the +y side.
    let touch = |p: Point3<f64>, n: Vector3<f64>| TouchReading::Contact {
        centre: truth * (p + n * model.tip_radius),
        normal: Unit::new_normalize(truth.rotation * n),
    };
    let readings = vec![
        touch(Point3::new(-0.02, -0.01, 0.015), Vector3::z()),
        touch(Point3::new(0.02, -0.01, 0.015), Vector3::z()),
        touch(Point3::new(0.0, 0.012, 0.015), Vector3::z()),
        touch(Point3::new(0.03, -0.012, 0.0), Vector3::x()),
        touch(Point3::new(0.03, 0.012, 0.0), Vector3::x()),
        touch(Point3::new(0.0, 0.02, 0.0), Vector3::y()),
    ];
    let s = Vector6::new(0.087, 0.087, 0.087, 5e-3, 5e-3, 5e-3);
    let off = Isometry3::from_parts(
        Translation3::new(0.004, -0.003, 0.002),
        UnitQuaternion::from_euler_angles(0.03, -0.04, 0.05),
    );
    let prior = CorrelatedPose::new(off * truth, Matrix6::from_diagonal(&s.component_mul(&s)))
        .expect("prior");
    (prior, readings, model)
}

#[divan::bench]
fn six_touches_six_dof(bencher: Bencher) {
    let (prior, readings, model) = scene();
    let config = ScalingSeries::default();
    bencher.bench(|| {
        let mut rng = StdRng::seed_from_u64(7);
        localize(black_box(&prior), &readings, &model, &config, &mut rng)
    });
}
