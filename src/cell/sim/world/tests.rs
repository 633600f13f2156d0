//! The sim world's physics: squeeze, press, sensor, holes at their
//! clearance.

use super::*;

fn settings() -> SimDescription {
    SimDescription::default()
}

/// Tool pointing down (z down), at `xyz`.
fn top_grasp(xyz: Vector3<f64>, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(xyz),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

fn block(name: &str, fixed: bool) -> PartGeometry {
    PartGeometry {
        name: name.to_string(),
        size: Vector3::new(0.02, 0.05, 0.11),
        fixed,
        features: Vec::new(),
        mesh: None,
    }
}

fn yaw(pose: &Isometry3<f64>) -> f64 {
    let r = pose.rotation.to_rotation_matrix();
    r[(1, 0)].atan2(r[(0, 0)])
}

/// Squeezes a box standing at `yaw0` (deg), `offset` (m) off the jaws'
/// centre, with 20 mm pads at 30 N; returns the box pose and the width.
fn squeeze(yaw0: f64, offset: f64) -> (Isometry3<f64>, f64, Isometry3<f64>) {
    let s = settings();
    let tool = top_grasp(Vector3::new(0.5, 0.0, 0.03), 0.0);
    let mut world = SimWorld::new(&s, &tool, MAX_OPENING);
    let start = Isometry3::new(
        Vector3::new(0.5 + offset, 0.0, 0.055),
        Vector3::z() * yaw0.to_radians(),
    );
    world
        .add_part(&block("b", false), &start, &s)
        .expect("builds");
    for _ in 0..200 {
        world.set_wrist_target(&tool);
        world.step();
    }
    world.drive_pads(0.03, 30.0);
    for _ in 0..2500 {
        world.set_wrist_target(&tool);
        world.step();
    }
    (
        world.part_pose("b").expect("the box"),
        world.finger_width(),
        world.hand_pose(),
    )
}

#[test]
fn a_squeezed_box_turns_to_face_alignment_and_ends_centred() {
    for (yaw0, offset) in [(30.0, 0.0), (10.0, 0.005), (40.0, -0.008), (-25.0, 0.003)] {
        let (pose, width, hand) = squeeze(yaw0, offset);
        let residual = yaw(&pose).to_degrees();
        let aligned = residual.abs().min((residual.abs() - 180.0).abs());
        let centre = hand.inverse() * pose;
        let tilt = (pose.rotation * Vector3::z())
            .angle(&Vector3::z())
            .to_degrees();
        assert!(aligned < 0.1, "from {yaw0}°: {residual}° left");
        assert!(
            centre.translation.x.abs() < 0.1e-3,
            "from {offset} m: {} m off centre",
            centre.translation.x
        );
        assert!((width - 0.02).abs() < 0.05e-3, "width {width}");
        assert!(tilt < 0.5, "tilted {tilt}°");
    }
}

fn pinned_block() -> PartGeometry {
    PartGeometry {
        features: vec![FeatureGeometry {
            name: "p1".into(),
            shape: FeatureShape::Pin,
            position: Vector3::new(0.0, 0.0, 0.055),
            radius: 0.004,
            length: 0.03,
        }],
        ..block("obj1", true)
    }
}

fn holed_block() -> PartGeometry {
    PartGeometry {
        features: vec![FeatureGeometry {
            name: "h1".into(),
            shape: FeatureShape::Hole,
            position: Vector3::new(0.0, 0.0, -0.055),
            radius: 0.0045,
            length: 0.03,
        }],
        ..block("obj2", false)
    }
}

/// Presses obj2's hole onto obj1's pin from `offset` (m) off the axis with
/// `force` (N) for `seconds`; returns how far obj2's bottom is above
/// the pin tip (negative: on the pin) and the sensor force.
fn press(offset: f64, force: f64, seconds: f64) -> (f64, Vector3<f64>) {
    press_part(&pinned_block(), &holed_block(), offset, force, seconds)
}

/// Presses `held` (its bore at its frame's x = y = 0, its bottom at
/// `-size.z / 2`) onto `base`'s pin (at its frame's x = y = 0, on its top
/// at `size.z / 2`).
/// `held` welded in the hand `offset` (m) along x off `base`'s pin, its
/// bottom 1 mm above the tip, after the hand settles; with the tool pose,
/// the pin tip's height and `held`'s half height.
fn over_the_pin(
    base: &PartGeometry,
    held: &PartGeometry,
    offset: f64,
) -> (SimWorld, Isometry3<f64>, f64, f64) {
    let s = settings();
    let pin = base
        .features
        .iter()
        .find(|f| f.shape == FeatureShape::Pin)
        .expect("a pin");
    let tip = base.size.z + pin.length;
    let half = held.size.z / 2.0;
    let held_pose = Isometry3::translation(0.5 + offset, 0.0, tip + 0.001 + half);
    let tool = top_grasp(
        held_pose.translation.vector - Vector3::z() * (half - 0.03),
        0.0,
    );
    let mut world = SimWorld::new(&s, &tool, MAX_OPENING);
    world
        .add_part(
            base,
            &Isometry3::translation(0.5, 0.0, base.size.z / 2.0),
            &s,
        )
        .expect("builds");
    world.add_part(held, &held_pose, &s).expect("builds");
    world.weld(&held.name);
    for _ in 0..100 {
        world.set_wrist_target(&tool);
        world.step();
    }
    (world, tool, tip, half)
}

fn press_part(
    base: &PartGeometry,
    held: &PartGeometry,
    offset: f64,
    force: f64,
    seconds: f64,
) -> (f64, Vector3<f64>) {
    let s = settings();
    let (mut world, tool, tip, half) = over_the_pin(base, held, offset);
    world.set_z_mode(ZMode::Press(force));
    for _ in 0..(seconds / s.dt_s) as usize {
        world.set_wrist_target(&tool);
        world.step();
    }
    let bottom = world.part_pose(&held.name).expect("held").translation.z - half;
    (bottom - tip, world.wrist_force())
}

/// A hexagonal prism `across` (m) across flats and `height` tall, centred
/// on its frame, with a blind bore of `radius` and `depth` up from the
/// middle of its bottom face, as a closed outward mesh: `segments` (a
/// multiple of 6) points around the bore, each joined to the point of the
/// hexagon at the same angle.
fn hex_prism(across: f64, height: f64, radius: f64, depth: f64, segments: usize) -> MeshGeometry {
    let apothem = across / 2.0;
    let (bottom, top, ceiling) = (-height / 2.0, height / 2.0, -height / 2.0 + depth);
    let angle = |k: usize| std::f64::consts::TAU * (k % segments) as f64 / segments as f64;
    // The hexagon's corners at 0°, 60°, …; its edges' normals at 30°, 90°, ….
    let rim = |k: usize| {
        let a = angle(k);
        let normal = (a / (std::f64::consts::PI / 3.0)).floor() * std::f64::consts::PI / 3.0
            + std::f64::consts::PI / 6.0;
        let r = apothem / (a - normal).cos();
        (r * a.cos(), r * a.sin())
    };
    let mut vertices = Vec::new();
    let ring = |vertices: &mut Vec<Vector3<f64>>, point: &dyn Fn(usize) -> (f64, f64), z| {
        let first = vertices.len() as u32;
        for k in 0..segments {
            let (x, y) = point(k);
            vertices.push(Vector3::new(x, y, z));
        }
        first
    };
    let outer_bottom = ring(&mut vertices, &rim, bottom);
    let outer_top = ring(&mut vertices, &rim, top);
    let circle = |k: usize| (radius * angle(k).cos(), radius * angle(k).sin());
    let bore_mouth = ring(&mut vertices, &circle, bottom);
    let bore_end = ring(&mut vertices, &circle, ceiling);
    let top_centre = vertices.len() as u32;
    vertices.push(Vector3::new(0.0, 0.0, top));
    let end_centre = vertices.len() as u32;
    vertices.push(Vector3::new(0.0, 0.0, ceiling));
    let mut triangles = Vec::new();
    let n = segments as u32;
    let next = |k: u32| (k + 1) % n;
    for k in 0..n {
        let j = next(k);
        // Counter-clockwise seen from outside.
        triangles.push([outer_bottom + k, outer_bottom + j, outer_top + j]);
        triangles.push([outer_bottom + k, outer_top + j, outer_top + k]);
        triangles.push([outer_top + k, outer_top + j, top_centre]);
        triangles.push([outer_bottom + k, bore_mouth + k, bore_mouth + j]);
        triangles.push([outer_bottom + k, bore_mouth + j, outer_bottom + j]);
        triangles.push([bore_mouth + k, bore_end + k, bore_end + j]);
        triangles.push([bore_mouth + k, bore_end + j, bore_mouth + j]);
        triangles.push([bore_end + k, end_centre, bore_end + j]);
    }
    MeshGeometry {
        vertices,
        triangles,
    }
}

/// The hexagon of issue #19 as a mesh part: 40 mm across flats, 60 mm
/// tall, a 4.5 mm bore 20 mm deep from the bottom.
fn hex_part(bore_radius: f64) -> PartGeometry {
    let mesh = hex_prism(0.04, 0.06, bore_radius, 0.02, 48);
    let (lo, hi) = mesh.bounds();
    PartGeometry {
        name: "hex".into(),
        size: hi - lo,
        fixed: false,
        features: vec![FeatureGeometry {
            name: "h1".into(),
            shape: FeatureShape::Hole,
            position: Vector3::new(0.0, 0.0, -0.03),
            radius: bore_radius,
            length: 0.02,
        }],
        mesh: Some(std::sync::Arc::new(mesh)),
    }
}

/// A fixed block with a 4 mm pin 30 mm long on its top.
fn small_pin_block() -> PartGeometry {
    PartGeometry {
        features: vec![FeatureGeometry {
            name: "p1".into(),
            shape: FeatureShape::Pin,
            position: Vector3::new(0.0, 0.0, 0.055),
            radius: 0.002,
            length: 0.03,
        }],
        ..block("obj1", true)
    }
}

#[test]
fn the_hexagon_mesh_is_closed_and_outward() {
    // Every edge in two triangles, run once each way; positive volume.
    let mesh = hex_prism(0.04, 0.06, 0.00225, 0.02, 48);
    let mut edges = std::collections::HashMap::new();
    let mut volume = 0.0;
    for t in &mesh.triangles {
        for i in 0..3 {
            *edges.entry((t[i], t[(i + 1) % 3])).or_insert(0) += 1;
        }
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
        volume += a.dot(&b.cross(&c)) / 6.0;
    }
    for (&(a, b), &count) in &edges {
        assert_eq!(count, 1, "edge {a}-{b} run {count} times one way");
        assert_eq!(edges.get(&(b, a)), Some(&1), "edge {a}-{b} open");
    }
    let hexagon = 3f64.sqrt() / 2.0 * 0.04 * 0.04 * 0.06;
    let bore = std::f64::consts::PI * 0.00225 * 0.00225 * 0.02;
    assert!(
        (volume - (hexagon - bore)).abs() < 1e-3 * hexagon,
        "volume {volume} m³, expected {}",
        hexagon - bore
    );
}

#[test]
fn a_mesh_part_settles_flat_on_the_table_with_its_mass_from_its_volume() {
    let s = settings();
    let tool = top_grasp(Vector3::new(0.5, 0.2, 0.3), 0.0);
    let mut world = SimWorld::new(&s, &tool, MAX_OPENING);
    let part = hex_part(0.00225);
    world
        .add_part(&part, &Isometry3::translation(0.5, 0.0, 0.031), &s)
        .expect("builds");
    for _ in 0..1000 {
        world.set_wrist_target(&tool);
        world.step();
    }
    let pose = world.part_pose("hex").expect("the hexagon");
    let tilt = (pose.rotation * Vector3::z())
        .angle(&Vector3::z())
        .to_degrees();
    assert!((pose.translation.z - 0.03).abs() < 0.05e-3, "{pose}");
    assert!(tilt < 0.05, "tilted {tilt}°");
    let body = &world.physics.bodies[world.parts["hex"].body];
    let volume =
        3f64.sqrt() / 2.0 * 0.04 * 0.04 * 0.06 - std::f64::consts::PI * 0.00225f64.powi(2) * 0.02;
    let mass = volume * s.part_density_kg_m3;
    assert!(
        (body.mass() - mass).abs() < 1e-3 * mass,
        "mass {} kg, expected {mass} kg",
        body.mass()
    );
}

#[test]
fn the_hexagon_bore_takes_its_pin_a_tenth_off_and_refuses_it_a_millimetre_off() {
    // 0.25 mm radial clearance: 0.1 mm off slides in, 1 mm off lands on
    // the bottom face and stays there.
    let (height, _) = press_part(&small_pin_block(), &hex_part(0.00225), 0.1e-3, 5.0, 1.0);
    assert!(
        height < -0.005,
        "the hexagon's bottom is {height} m above the pin tip"
    );
    let (height, force) = press_part(&small_pin_block(), &hex_part(0.00225), 1.0e-3, 5.0, 0.5);
    assert!(height.abs() < 0.05e-3, "penetration or lift {height} m");
    assert!((-force.z - 5.0).abs() < 0.5, "sensor {force}");
}

#[test]
fn a_mesh_bore_at_the_box_clearance_behaves_like_the_box_hole() {
    // The box's hole and pin (4.5 mm in, 4 mm out): 0.25 mm off drops in,
    // 1.5 mm off stays up, as for the box built of convex pieces.
    let (height, _) = press_part(&pinned_block(), &hex_part(0.0045), 0.25e-3, 5.0, 1.0);
    assert!(
        height < -0.005,
        "the hexagon's bottom is {height} m above the pin tip"
    );
    let (height, force) = press_part(&pinned_block(), &hex_part(0.0045), 1.5e-3, 5.0, 0.5);
    assert!(height.abs() < 0.05e-3, "penetration or lift {height} m");
    assert!((-force.z - 5.0).abs() < 0.5, "sensor {force}");
}

#[test]
fn a_peg_a_quarter_millimetre_off_drops_in_under_5_newtons() {
    let (height, _) = press(0.25e-3, 5.0, 1.0);
    assert!(
        height < -0.005,
        "obj2's bottom is {height} m above the pin tip"
    );
}

#[test]
fn a_peg_far_off_stays_on_the_surface() {
    let (height, force) = press(1.5e-3, 5.0, 0.5);
    assert!(height.abs() < 0.05e-3, "penetration or lift {height} m");
    assert!((-force.z - 5.0).abs() < 0.5, "sensor {force}");
}

#[test]
fn the_sensor_reads_the_contact_force_the_solver_applies() {
    // A plain box pressed on the table (convex on convex, where contact
    // impulses read right): the table pushes with press + weight.
    let s = settings();
    let box_pose = Isometry3::translation(0.5, 0.0, 0.0551);
    let tool = top_grasp(box_pose.translation.vector, 0.0);
    let mut world = SimWorld::new(&s, &tool, MAX_OPENING);
    world
        .add_part(&block("b", false), &box_pose, &s)
        .expect("builds");
    world.weld("b");
    world.set_z_mode(ZMode::Press(5.0));
    for _ in 0..800 {
        world.set_wrist_target(&tool);
        world.step();
    }
    let body = world.parts["b"].body;
    let collider = world.physics.bodies[body].colliders()[0];
    let contact: f64 = world
        .physics
        .narrow_phase
        .contact_pairs_with(collider)
        .map(|pair| pair.total_impulse().z.abs())
        .sum::<f64>()
        / s.dt_s;
    let weight = 0.02 * 0.05 * 0.11 * 2700.0 * 9.81;
    let sensor = -world.wrist_force().z;
    assert!(
        (contact - weight - sensor).abs() < 0.5,
        "table {contact} N, weight {weight} N, sensor {sensor} N"
    );
}

#[test]
fn the_sensor_reads_a_held_weight() {
    let s = settings();
    let tool = top_grasp(Vector3::new(0.5, 0.0, 0.3), 0.0);
    let mut world = SimWorld::new(&s, &tool, MAX_OPENING);
    let part = block("w", false);
    world
        .add_part(&part, &Isometry3::translation(0.5, 0.0, 0.3), &s)
        .expect("builds");
    world.weld("w");
    for _ in 0..2000 {
        world.set_wrist_target(&tool);
        world.step();
    }
    let mass = 0.02 * 0.05 * 0.11 * 2700.0;
    // Down is the tool's +z.
    let force = world.wrist_force();
    assert!(
        (force.z - mass * 9.81).abs() < 0.01 * mass * 9.81,
        "{force}"
    );
    assert!(force.xy().norm() < 1e-3, "{force}");
}

#[test]
fn the_sensor_reads_the_torque_of_an_off_centre_load() {
    for (dt, offset) in [
        (0.002, Vector3::new(0.0, -0.02, 0.0)),
        (0.001, Vector3::new(0.01, 0.0, 0.0)),
        (0.002, Vector3::new(0.015, 0.01, 0.0)),
    ] {
        let s = SimDescription {
            dt_s: dt,
            ..settings()
        };
        let tool = top_grasp(Vector3::new(0.5, 0.0, 0.3), 0.0);
        let mut world = SimWorld::new(&s, &tool, MAX_OPENING);
        world
            .add_part(
                &block("w", false),
                &Isometry3::translation(0.5 + offset.x, offset.y, 0.3),
                &s,
            )
            .expect("builds");
        world.weld("w");
        for _ in 0..(4.0 / dt) as usize {
            world.set_wrist_target(&tool);
            world.step();
        }
        let weight = 0.02 * 0.05 * 0.11 * 2700.0 * 9.81;
        // In the tool frame (x kept, y and z flipped) the lever is (ox, −oy, 0) and the load (0, 0, W).
        let lever = Vector3::new(offset.x, -offset.y, 0.0);
        let expected = lever.cross(&Vector3::new(0.0, 0.0, weight));
        let torque = world.wrist_torque();
        assert!(
            (torque - expected).norm() < 0.02 * weight * 0.02,
            "dt {dt}, lever {lever}: {torque} against {expected}"
        );
    }
}

/// Slides `held` pressed with `force` (N) at 2 mm/s along −x from 1.5 mm
/// off `base`'s pin across it; returns how far it has sunk onto the pin (m)
/// when its bore's axis is `past` (m) beyond the pin's.
fn slide_across(base: &PartGeometry, held: &PartGeometry, force: f64, past: f64) -> f64 {
    let s = settings();
    let (mut world, mut tool, tip, half) = over_the_pin(base, held, 1.5e-3);
    world.set_z_mode(ZMode::Press(force));
    for _ in 0..(0.5 / s.dt_s) as usize {
        world.set_wrist_target(&tool);
        world.step();
    }
    for _ in 0..(2.0 / s.dt_s) as usize {
        tool.translation.vector.x -= 0.002 * s.dt_s;
        world.set_wrist_target(&tool);
        world.step();
        let pose = world.part_pose(&held.name).expect("held");
        if pose.translation.x - 0.5 < -past {
            return tip + half - pose.translation.z;
        }
    }
    0.0
}

#[test]
fn a_bore_sliding_over_its_pin_drops_onto_it_as_it_passes() {
    // Parry's reused contact manifolds held the bore up on the face it slid
    // off until its far wall caught the pin: the hexagon slid over its pin
    // and sank 0.2 mm at its far wall, 0.25 mm past.
    for (what, base, held) in [
        ("hexagon", small_pin_block(), hex_part(0.00225)),
        ("block", pinned_block(), holed_block()),
    ] {
        let sunk = slide_across(&base, &held, 10.0, 0.2e-3);
        assert!(sunk > 0.5e-3, "the {what} sank {sunk} m");
    }
}
