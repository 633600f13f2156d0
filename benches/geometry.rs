//! Benchmarks of the geometry layer (divan) on the example hexagonal prism
//! with its bore, subdivided to ~4 500 triangles (each facet split in four,
//! twice: the same solid, finer): reading and proving the STL (weld,
//! topology, volume, BVH), finding the bore, the section hull a grasp
//! closes on, one ray cast and one inside test. The checker's whole work on
//! a mesh part is the first two. Run: `cargo bench --bench geometry`.

use nalgebra::Vector3;
use sigmatask::geometry::features;
use sigmatask::geometry::mesh::Mesh;
use sigmatask::geometry::stl::{self, Facet};

fn main() {
    divan::main();
}

fn split(facets: &[Facet]) -> Vec<Facet> {
    facets
        .iter()
        .flat_map(|[a, b, c]| {
            let (ab, bc, ca) = ((a + b) / 2.0, (b + c) / 2.0, (c + a) / 2.0);
            [[*a, ab, ca], [ab, *b, bc], [ca, bc, *c], [ab, bc, ca]]
        })
        .collect()
}

fn fine_hex() -> Vec<u8> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tasks/parts/hex_bore.stl");
    let facets = stl::parse(&std::fs::read(path).expect("the example part")).expect("STL");
    stl::write_binary(&split(&split(&facets)))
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
