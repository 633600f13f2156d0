//! Benchmarks of the simulated cell (divan): a compliant spiral search in
//! contact, 5 s of cell time, and building the world for a mesh part. Run:
//! `cargo bench --bench sim`. The ratio of simulated to wall time is 5 s
//! divided by the reported time.

use divan::Bencher;

#[path = "../tests/common/search.rs"]
mod search;

fn main() {
    divan::main();
}

/// 5 s of spiral search pressed on the pin's top, never over the hole.
#[divan::bench(sample_count = 10)]
fn spiral_search_in_contact_5_s(bencher: Bencher) {
    bencher
        .with_inputs(|| search::pressed_on_the_pin(2.5e-3, 1))
        .bench_local_values(|(mut cell, pin)| {
            let path = search::spiral([pin[0], pin[1] + 2.5e-3], 0.5e-3, 0.8e-3);
            let repeated: Vec<_> = path.iter().cycle().take(path.len() * 50).copied().collect();
            search::search(cell.as_mut(), repeated, 5.0, 5.0)
        });
}

/// The example hexagonal prism with its bore, each facet split in four
/// `times` times (the same solid, finer), as a part's geometry.
fn fine_hexagon(times: usize) -> sigmatask::cell::PartGeometry {
    use sigmatask::geometry::{mesh::Mesh, stl};
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tasks/parts/hex_bore.stl");
    let facets = stl::parse(&std::fs::read(path).expect("the example part")).expect("STL");
    let facets = stl::subdivided(&facets, times);
    let mesh = Mesh::from_facets(&facets, 1e-3).expect("a solid");
    let (lo, hi) = mesh.bounds();
    sigmatask::cell::PartGeometry {
        name: "hex".into(),
        size: hi - lo,
        fixed: false,
        features: vec![sigmatask::cell::FeatureGeometry {
            name: "h1".into(),
            shape: sigmatask::cell::FeatureShape::Hole,
            position: nalgebra::Vector3::new(0.0, 0.0, -0.030),
            radius: 0.00225,
            length: 0.020,
        }],
        mesh: Some(std::sync::Arc::new(sigmatask::cell::MeshGeometry {
            vertices: mesh.vertices().to_vec(),
            triangles: mesh.triangles().to_vec(),
        })),
    }
}

/// Building the simulated cell's world for one mesh part (278 triangles
/// split to 4 448 and to 17 792) with its bore: the table, the hand, the
/// part's convex pieces (its hull, the layer around the bore cut into the
/// hull's section and the bore's wedges), and the 200 steps (0.4 s of cell
/// time) that let it settle on the table.
#[divan::bench(sample_count = 10, args = [2, 3])]
fn prepare_a_cell_with_a_mesh_part(bencher: Bencher, splits: usize) {
    let part = fine_hexagon(splits);
    let description = sigmatask::cell::CellDescription::builtin();
    bencher.bench_local(|| {
        let mut cell = sigmatask::cell::open(&description, 1).expect("opens");
        cell.prepare(std::slice::from_ref(&part)).expect("builds");
        cell
    });
}
