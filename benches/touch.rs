//! Benchmark of touch localization (divan): six touches on three faces of
//! a 60 × 40 × 30 mm box, and on four faces of the hexagonal prism of
//! `tasks/parts/` as a mesh of 17 792 triangles (its 278 facets each split
//! in four three times over), σ_p 10 µm, from a 5 mm / 5° prior, the
//! Scaling Series and its polish into 2 000 posterior particles. Run
//! `cargo bench --bench touch` (target ≤ 200 ms for 5 000 triangles on one
//! core: `RAYON_NUM_THREADS=1`). A mesh's distance is found among its
//! planar faces and their creases, so the triangles' count hardly shows
//! (split once more, 71 168 triangles: the same time to the noise).
//! On the 2-core machine, 100 samples a run (the times come in two
//! clusters, run to run): the box 91–115 ms median; the mesh, over ten
//! runs, 138–197 ms median and 127–141 ms fastest, against 166–215 ms and
//! 156–165 ms over seven runs of the binary before the likelihood stopped
//! looking for surfaces beyond its outlier distance (the same beliefs to
//! the bit).
//! (Until then this bench was named for 4 448 triangles: it had 17 792.)

use divan::{Bencher, black_box};
use nalgebra::{Isometry3, Matrix6, Point3, Translation3, Unit, UnitQuaternion, Vector3, Vector6};
use rand::SeedableRng;
use rand::rngs::StdRng;
use sigmatask::belief::CorrelatedPose;
use sigmatask::estimate::touch::{
    ProximityModel, ScalingSeries, TouchMesh, TouchReading, TouchShape, localize,
};
use sigmatask::geometry::mesh::Mesh;
use sigmatask::geometry::stl;
use std::sync::Arc;

fn main() {
    divan::main();
}

fn scene() -> (CorrelatedPose, Vec<TouchReading>, ProximityModel) {
    let model = ProximityModel {
        shape: TouchShape::Box(Vector3::new(0.03, 0.02, 0.015)),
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

/// The example prism, each facet split in four `times` times.
fn fine_hexagon(times: usize) -> Mesh {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tasks/parts/hex_bore.stl");
    let facets = stl::parse(&std::fs::read(path).expect("the example part")).expect("STL");
    let facets = stl::subdivided(&facets, times);
    Mesh::from_facets(&facets, 1e-3).expect("a solid")
}

#[divan::bench]
fn six_touches_six_dof_on_a_17792_triangle_mesh(bencher: Bencher) {
    let mesh = Arc::new(fine_hexagon(3));
    assert_eq!(mesh.triangles().len(), 17_792);
    let model = ProximityModel {
        shape: TouchShape::Mesh(Arc::new(TouchMesh::new(mesh))),
        tip_radius: 0.003,
        sigma_position: 1e-5,
        sigma_normal: 0.1,
        outlier_distance: 5.0,
    };
    let truth = Isometry3::from_parts(
        Translation3::new(0.5, 0.1, 0.03),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
    );
    // Three on the top, two on the flat facing +y, one on the flat at −30°
    // from +x (its outward normal).
    let touch = |p: Point3<f64>, n: Vector3<f64>| TouchReading::Contact {
        centre: truth * (p + n * model.tip_radius),
        normal: Unit::new_normalize(truth.rotation * n),
    };
    let side = |angle: f64, along: f64, z: f64| {
        let n = Vector3::new(angle.cos(), angle.sin(), 0.0);
        let t = Vector3::new(-angle.sin(), angle.cos(), 0.0);
        (Point3::from(n * 0.02 + t * along + Vector3::z() * z), n)
    };
    let (a, na) = side(std::f64::consts::FRAC_PI_2, -0.006, 0.01);
    let (b, nb) = side(std::f64::consts::FRAC_PI_2, 0.006, -0.01);
    let (c, nc) = side(-std::f64::consts::FRAC_PI_6, 0.004, 0.0);
    let readings = vec![
        touch(Point3::new(-0.01, -0.008, 0.03), Vector3::z()),
        touch(Point3::new(0.012, -0.004, 0.03), Vector3::z()),
        touch(Point3::new(0.0, 0.012, 0.03), Vector3::z()),
        touch(a, na),
        touch(b, nb),
        touch(c, nc),
    ];
    let s = Vector6::new(0.087, 0.087, 0.087, 5e-3, 5e-3, 5e-3);
    let off = Isometry3::from_parts(
        Translation3::new(0.004, -0.003, 0.002),
        UnitQuaternion::from_euler_angles(0.03, -0.04, 0.05),
    );
    let prior = CorrelatedPose::new(off * truth, Matrix6::from_diagonal(&s.component_mul(&s)))
        .expect("prior");
    let config = ScalingSeries::default();
    bencher.bench(|| {
        let mut rng = StdRng::seed_from_u64(7);
        localize(black_box(&prior), &readings, &model, &config, &mut rng)
    });
}
