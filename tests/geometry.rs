//! The geometry layer on the repository's example parts (written by
//! `scripts/make_parts.py`): each file reads as a closed solid of the right
//! volume, its bore is found where it is and refused where it is not, its
//! symmetries are found, and a task of mesh parts checks cleanly and runs
//! every step.

use nalgebra::Vector3;
use sigmatask::geometry::PartShape;
use sigmatask::geometry::features::{self, HoleFinding, PinFinding};
use sigmatask::geometry::mesh::Mesh;
use sigmatask::geometry::stl;
use std::f64::consts::PI;
use std::path::Path;
use std::sync::Arc;

fn part(name: &str) -> Mesh {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tasks/parts")
        .join(name);
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Mesh::from_facets(&stl::parse(&bytes).expect("an STL file"), 1e-3).expect("a closed solid")
}

/// The area of the 64-gon whose inscribed circle has radius `r`.
fn bore_area(r: f64) -> f64 {
    let n = 64.0;
    n * r * r * (PI / n).tan()
}

#[test]
fn the_hexagonal_prism_has_its_volume_centre_and_width() {
    let hex = part("hex_bore.stl");
    let across = 0.040;
    let hexagon = across * across * 3f64.sqrt() / 2.0;
    let expected = hexagon * 0.060 - bore_area(0.00225) * 0.020;
    assert!(
        (hex.volume() - expected).abs() < 1e-6 * expected,
        "{} vs {expected}",
        hex.volume()
    );
    // The bore, below the middle, lifts the centre of volume slightly.
    let lift = bore_area(0.00225) * 0.020 * 0.020 / expected;
    assert!((hex.centroid() - Vector3::z() * lift).norm() < 1e-7);
    let shape = PartShape::Mesh(Arc::new(hex));
    for height in [-0.029, 0.0, 0.029] {
        let width = shape.narrowest_width(height).expect("a section");
        assert!((width - across).abs() < 1e-7, "{width}");
    }
    assert_eq!(shape.footprint(0.031), None);
}

#[test]
fn a_bore_is_found_where_it_is_and_measured() {
    let hex = part("hex_bore.stl");
    let mouth = Vector3::new(0.0, 0.0, -0.030);
    match features::find_hole(&hex, &mouth, 0.00225, 0.020) {
        HoleFinding::Found {
            outward,
            radius,
            depth,
        } => {
            assert_eq!(outward, -1.0);
            // The 64-gon's wall lies between its inscribed and its
            // circumscribed circle.
            assert!(radius.0 >= 0.00225 - 1e-7 && radius.1 <= 0.00225 / (PI / 64.0).cos() + 1e-7);
            assert!((depth - 0.020).abs() < 1e-7, "{depth}");
        }
        other => panic!("{other:?}"),
    }
    // Half a millimetre off its axis, the cast runs into the wall.
    let off = mouth + Vector3::x() * 0.0025;
    assert!(matches!(
        features::find_hole(&hex, &off, 0.00225, 0.020),
        HoleFinding::Blocked { .. } | HoleFinding::NoFace
    ));
    // On the top face there is no bore at all.
    assert!(matches!(
        features::find_hole(&hex, &Vector3::new(0.0, 0.0, 0.030), 0.00225, 0.020),
        HoleFinding::Blocked { clear, outward } if clear < 1e-6 && outward == 1.0
    ));
    // The box as a mesh has obj2's bore, 30 mm deep.
    let boxed = part("box_bore.stl");
    assert!(matches!(
        features::find_hole(&boxed, &Vector3::new(0.0, 0.0, -0.055), 0.0045, 0.030),
        HoleFinding::Found { depth, .. } if (depth - 0.030).abs() < 1e-7
    ));
}

#[test]
fn a_pin_seat_is_on_the_face_or_refused() {
    let bracket = part("bracket.stl");
    assert_eq!(
        features::find_pin_seat(&bracket, &Vector3::new(0.010, 0.0, 0.008), 0.002),
        PinFinding::OnFace { outward: 1.0 }
    );
    // Its base would hang over the edge of the leg.
    assert!(matches!(
        features::find_pin_seat(&bracket, &Vector3::new(0.029, 0.0, 0.008), 0.002),
        PinFinding::OffSurface { .. }
    ));
    // Inside the upright leg's face, not on a face normal to z.
    assert!(matches!(
        features::find_pin_seat(&bracket, &Vector3::new(-0.026, 0.0, 0.030), 0.002),
        PinFinding::OffSurface { .. }
    ));
}

#[test]
fn binary_and_ascii_give_the_same_solid() {
    let ascii = part("box_bore.stl");
    let facets: Vec<stl::Facet> = ascii
        .triangles()
        .iter()
        .map(|t| t.map(|i| ascii.vertices()[i as usize] * 1e3))
        .collect();
    let binary =
        Mesh::from_facets(&stl::parse(&stl::write_binary(&facets)).unwrap(), 1e-3).unwrap();
    assert_eq!(binary.triangles().len(), ascii.triangles().len());
    assert!((binary.volume() - ascii.volume()).abs() < 1e-9 * ascii.volume());
}

#[test]
fn a_task_of_mesh_parts_checks_and_every_step_runs() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/check/ok/mesh_parts.task");
    let source = std::fs::read_to_string(&path).unwrap();
    let compiled = sigmatask::compile(&source, Some(&path));
    let task = compiled.task.as_ref().expect("it checks");
    let hex = &task.parts[task.part_named("hex").unwrap()];
    assert!(matches!(hex.shape, PartShape::Mesh(_)));
    assert_eq!(hex.features[0].outward, -1.0);
    assert!((hex.size - Vector3::new(0.040 / (PI / 6.0).cos(), 0.040, 0.060)).norm() < 1e-7);
    assert!(
        compiled.preflight().is_empty(),
        "{:?}",
        compiled.preflight()
    );
    // A touch of a mesh part runs.
    let touched = format!("{source}\ntouch localize bracket touches=6\n");
    let compiled = sigmatask::compile(&touched, Some(&path));
    assert!(compiled.task.is_some());
    assert!(
        compiled.preflight().is_empty(),
        "{:?}",
        compiled.preflight()
    );
    // And so does a place.
    let placed = source.replace("release hex", "place hex on table\nrelease hex");
    let compiled = sigmatask::compile(&placed, Some(&path));
    assert!(compiled.task.is_some(), "{:?}", compiled.diagnostics);
    assert!(
        compiled.preflight().is_empty(),
        "{:?}",
        compiled.preflight()
    );
}

/// The cloud a pinhole camera at the origin (looking along +z) sees of
/// `mesh` at `camera_from_part`: one ray per pixel of a `n × n` grid over
/// the part's neighbourhood, each hit exact.
fn render(
    mesh: &Mesh,
    camera_from_part: &nalgebra::Isometry3<f64>,
    n: usize,
) -> Vec<nalgebra::Point3<f64>> {
    let centre = camera_from_part.translation.vector;
    let reach = 0.06 / centre.z;
    let part_from_camera = camera_from_part.inverse();
    let origin = part_from_camera.translation.vector;
    let mut points = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let u = centre.x / centre.z + reach * (2.0 * i as f64 / (n - 1) as f64 - 1.0);
            let v = centre.y / centre.z + reach * (2.0 * j as f64 / (n - 1) as f64 - 1.0);
            let dir = Vector3::new(u, v, 1.0).normalize();
            if let Some((t, _)) = mesh.ray(&origin, &(part_from_camera.rotation * dir), 2.0) {
                points.push(nalgebra::Point3::from(dir * t));
            }
        }
    }
    points
}

#[test]
fn a_cloud_registers_to_the_mesh_point_to_plane() {
    use sigmatask::estimate::camera::{BoxSurface, register, register_to};
    let hex = part("hex_bore.stl");
    // Seen obliquely from 0.6 m, so that three faces are in view.
    let truth =
        nalgebra::Isometry3::new(Vector3::new(0.02, -0.01, 0.6), Vector3::new(2.3, 0.4, 0.3));
    let cloud = render(&hex, &truth, 60);
    assert!(cloud.len() > 500, "{} points", cloud.len());
    let start = nalgebra::Isometry3::new(
        Vector3::new(0.022, -0.008, 0.603),
        Vector3::new(2.33, 0.37, 0.32),
    );
    let fit = register_to(&cloud, &hex, &start).expect("a fit");
    let error = truth.inverse() * fit.camera_from_part;
    assert!(error.translation.vector.norm() < 1e-6, "{error}");
    assert!(error.rotation.angle() < 1e-5, "{error}");
    assert!(fit.rms < 1e-6, "{}", fit.rms);
    // The box as a mesh and the box in closed form agree on the same cloud
    // (its bore, on the bottom, is out of view).
    let boxed = part("box_bore.stl");
    let truth = nalgebra::Isometry3::new(Vector3::new(0.0, 0.02, 0.7), Vector3::new(2.6, 0.3, 0.2));
    let cloud = render(&boxed, &truth, 60);
    let start = nalgebra::Isometry3::new(
        Vector3::new(0.002, 0.018, 0.702),
        Vector3::new(2.62, 0.28, 0.21),
    );
    let by_mesh = register_to(&cloud, &boxed, &start).unwrap();
    let by_box = register(&cloud, &Vector3::new(0.01, 0.025, 0.055), &start).unwrap();
    let by_surface = register_to(
        &cloud,
        &BoxSurface(Vector3::new(0.01, 0.025, 0.055)),
        &start,
    )
    .unwrap();
    assert_eq!(by_box, by_surface);
    let apart = by_mesh.camera_from_part.inverse() * by_box.camera_from_part;
    assert!(
        apart.translation.vector.norm() < 1e-6 && apart.rotation.angle() < 1e-5,
        "{apart}"
    );
}

#[test]
fn the_stable_poses_are_the_hull_faces_the_centre_projects_into() {
    use sigmatask::geometry::stable::stable_poses;
    let hex = part("hex_bore.stl");
    let poses = stable_poses(&hex);
    // Two ends and six sides.
    assert_eq!(poses.len(), 8, "{poses:?}");
    let lift = bore_area(0.00225) * 0.020 * 0.020 / hex.volume();
    let standing = poses
        .iter()
        .find(|p| p.down.z < -0.999)
        .expect("on its bottom");
    assert!((standing.centroid_height - (0.030 + lift)).abs() < 1e-7);
    // Standing, the centre projects 20 mm inside every flat.
    assert!(
        (standing.margin - 0.020).abs() < 1e-7,
        "{}",
        standing.margin
    );
    let sides: Vec<_> = poses.iter().filter(|p| p.down.z.abs() < 1e-9).collect();
    assert_eq!(sides.len(), 6);
    for side in sides {
        assert!((side.centroid_height - 0.020).abs() < 1e-7);
        // Its orientation puts the side face down.
        let down = side.rotation() * side.down.into_inner();
        assert!((down + Vector3::z()).norm() < 1e-12);
    }
    // A box rests on each of its six faces; the bracket not on the end of
    // its base leg (8 mm tall, under a centre higher than that).
    assert_eq!(stable_poses(&part("box_bore.stl")).len(), 6);
    let bracket = stable_poses(&part("bracket.stl"));
    assert!(bracket.iter().any(|p| p.down.z < -0.999));
    assert!(!bracket.iter().any(|p| p.down.x > 0.999), "{bracket:?}");
}

#[test]
fn without_a_prior_a_resting_hexagon_registers_in_all_the_ways_it_looks_alike() {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use sigmatask::estimate::camera::register_resting;
    use sigmatask::geometry::stable::stable_poses;
    let hex = part("hex_bore.stl");
    // The camera 0.6 m from the table, tilted 30° from looking straight
    // down; the prism stands on its bottom, turned 17°.
    let camera_from_table = Isometry3::from_parts(
        Translation3::new(0.0, 0.1, 0.6),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 150f64.to_radians()),
    );
    let table_from_part = Isometry3::new(
        Vector3::new(0.01, -0.02, 0.030),
        Vector3::z() * 17f64.to_radians(),
    );
    let truth = camera_from_table * table_from_part;
    let cloud = render(&hex, &truth, 70);
    assert!(cloud.len() > 500, "{}", cloud.len());
    let up = camera_from_table.rotation * Vector3::z();
    let modes = register_resting(&cloud, &hex, &stable_poses(&hex), &up).expect("fits");
    // The outer prism's corners: a mode is right when it puts them where
    // the truth does, whichever corner goes where.
    let r = 0.020 / (PI / 6.0).cos();
    let corners: Vec<Vector3<f64>> = (0..12)
        .map(|k| {
            let a = PI / 3.0 * (k % 6) as f64;
            Vector3::new(r * a.cos(), r * a.sin(), if k < 6 { -0.030 } else { 0.030 })
        })
        .collect();
    let matches = |fit: &Isometry3<f64>| {
        corners.iter().all(|c| {
            let seen = fit * nalgebra::Point3::from(*c);
            corners
                .iter()
                .any(|t| (truth * nalgebra::Point3::from(*t) - seen).norm() < 0.5e-3)
        })
    };
    assert!(!modes.is_empty());
    for mode in &modes {
        assert!(mode.rms < 20e-6, "{}", mode.rms);
        assert!(
            matches(&mode.camera_from_part),
            "a mode off the prism: {}",
            mode.camera_from_part
        );
    }
    // Six turns 60° apart look alike: each is a mode, and the truth is one
    // of them. Upside down would fit the sides and top as well, but the
    // top would have the bore's mouth where the camera sees it solid: not
    // a mode.
    assert_eq!(modes.len(), 6);
    assert!(modes.iter().any(|m| {
        let apart = truth.inverse() * m.camera_from_part;
        apart.translation.vector.norm() < 1e-4 && apart.rotation.angle() < 1e-3
    }));
}

#[test]
fn a_part_knows_the_turns_that_map_it_onto_itself() {
    use sigmatask::geometry::symmetry::symmetries;
    // The hexagon with its bore from below: six turns about z, no flip
    // (upside down the bore would be on top). Its bore is a 64-gon, which
    // a 60° turn maps onto itself only to within its chords' sag (2.7 µm):
    // at 1 µm only the half turn is a symmetry.
    let hex = symmetries(&part("hex_bore.stl"), 10e-6);
    assert_eq!(hex.len(), 6);
    assert_eq!(symmetries(&part("hex_bore.stl"), 1e-6).len(), 2);
    for s in &hex {
        let angle = s.rotation.angle().to_degrees();
        assert!(
            (angle / 60.0 - (angle / 60.0).round()).abs() < 1e-9,
            "{angle}°"
        );
        assert!((s.rotation * Vector3::z() - Vector3::z()).norm() < 1e-12);
    }
    // The box with its centred bore from below: a half turn about z. The
    // L-bracket has none.
    assert_eq!(symmetries(&part("box_bore.stl"), 10e-6).len(), 2);
    assert_eq!(symmetries(&part("bracket.stl"), 10e-6).len(), 1);
}
