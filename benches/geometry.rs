//! Benchmarks of the geometry layer (divan) on the example hexagonal prism
//! with its bore, subdivided to ~4 500 triangles (each facet split in four,
//! twice: the same solid, finer): reading and proving the STL (weld,
//! topology, volume, BVH), finding the bore, the section hull a grasp
//! closes on, one ray cast and one inside test. The checker's whole work on
//! a mesh part is the first two; a 1 000-point registration is the
//! camera estimator's inner step. Run: `cargo bench --bench geometry`.

use nalgebra::Vector3;
use sigmatask::geometry::features;
use sigmatask::geometry::mesh::Mesh;
use sigmatask::geometry::stl;

fn main() {
    divan::main();
}

fn fine_hex() -> Vec<u8> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tasks/parts/hex_bore.stl");
    let facets = stl::parse(&std::fs::read(path).expect("the example part")).expect("STL");
    stl::write_binary(&stl::subdivided(&facets, 2))
}

#[divan::bench(sample_count = 20)]
fn read_and_prove_the_stl(bencher: divan::Bencher) {
    let bytes = fine_hex();
    bencher.bench_local(|| {
        let mesh = Mesh::from_facets(&stl::parse(&bytes).unwrap(), 1e-3).unwrap();
        assert!(mesh.triangles().len() > 4_000);
        mesh
    });
}

fn mesh() -> Mesh {
    Mesh::from_facets(&stl::parse(&fine_hex()).unwrap(), 1e-3).unwrap()
}

#[divan::bench(sample_count = 50)]
fn find_the_bore(bencher: divan::Bencher) {
    let mesh = mesh();
    let mouth = Vector3::new(0.0, 0.0, -0.030);
    bencher.bench_local(|| {
        let found = features::find_hole(&mesh, &mouth, 0.00225, 0.020);
        assert!(matches!(found, features::HoleFinding::Found { .. }));
    });
}

#[divan::bench(sample_count = 50)]
fn section_hull(bencher: divan::Bencher) {
    let mesh = mesh();
    bencher.bench_local(|| mesh.section_hull(0.01).unwrap());
}

#[divan::bench(sample_count = 100)]
fn one_ray_and_one_inside_test(bencher: divan::Bencher) {
    let mesh = mesh();
    let origin = Vector3::new(0.1, 0.001, 0.002);
    let dir = Vector3::new(-1.0, 0.01, 0.02).normalize();
    bencher.bench_local(|| {
        (
            mesh.ray(&origin, &dir, 1.0).unwrap(),
            mesh.contains(&Vector3::new(0.01, 0.0, 0.0)),
        )
    });
}

/// The signed distance of a point 3 mm off a side of the fine prism
/// (the touch model's query, once per reading and pose).
#[divan::bench(sample_count = 100)]
fn one_signed_distance(bencher: divan::Bencher) {
    let mesh = mesh();
    let p = Vector3::new(0.0051, 0.0231, 0.012);
    bencher.bench_local(|| mesh.signed_distance(divan::black_box(&p)));
}

/// One registration of a 1 000-point cloud to the fine hexagonal prism
/// (point-to-plane Gauss–Newton through the BVH, trimmed), from a start
/// 2 mm and 2° off. The cloud is cast on the mesh from a camera 0.6 m away.
#[divan::bench(sample_count = 20)]
fn register_a_1000_point_cloud(bencher: divan::Bencher) {
    use nalgebra::{Isometry3, Point3};
    let mesh = mesh();
    let truth = Isometry3::new(Vector3::new(0.02, -0.01, 0.6), Vector3::new(2.3, 0.4, 0.3));
    let part_from_camera = truth.inverse();
    let mut cloud = Vec::new();
    let n = 64;
    for i in 0..n {
        for j in 0..n {
            let u = truth.translation.x / 0.6 + 0.07 * (2.0 * i as f64 / (n - 1) as f64 - 1.0);
            let v = truth.translation.y / 0.6 + 0.07 * (2.0 * j as f64 / (n - 1) as f64 - 1.0);
            let dir = Vector3::new(u, v, 1.0).normalize();
            let origin = part_from_camera.translation.vector;
            if let Some((t, _)) = mesh.ray(&origin, &(part_from_camera.rotation * dir), 2.0) {
                cloud.push(Point3::from(dir * t));
            }
        }
    }
    assert!(
        cloud.len() >= 1000,
        "the camera sees too little of the part"
    );
    // 1 000 of them, spread over all it sees.
    let cloud: Vec<_> = (0..1000).map(|k| cloud[k * cloud.len() / 1000]).collect();
    let start = Isometry3::new(
        Vector3::new(0.0215, -0.0085, 0.601),
        Vector3::new(2.33, 0.38, 0.31),
    );
    bencher.bench_local(|| {
        let fit = sigmatask::estimate::camera::register_to(&cloud, &mesh, &start).unwrap();
        assert!((fit.camera_from_part.translation.vector - truth.translation.vector).norm() < 1e-5);
        fit
    });
}
