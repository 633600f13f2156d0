//! The sim world's physics: squeeze, press, sensor, holes at their
//! clearance.

use super::*;
use crate::cell::FeatureGeometry;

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
    world.add_part(&block("b", false), &start, &s);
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
    let s = settings();
    let tip = 0.14;
    let obj2_pose = Isometry3::translation(0.5 + offset, 0.0, tip + 0.001 + 0.055);
    let tool = top_grasp(obj2_pose.translation.vector - Vector3::z() * 0.025, 0.0);
    let mut world = SimWorld::new(&s, &tool, MAX_OPENING);
    world.add_part(
        &pinned_block(),
        &Isometry3::translation(0.5, 0.0, 0.055),
        &s,
    );
    world.add_part(&holed_block(), &obj2_pose, &s);
    world.weld("obj2");
    for _ in 0..100 {
        world.set_wrist_target(&tool);
        world.step();
    }
    world.set_z_mode(ZMode::Press(force));
    for _ in 0..(seconds / s.dt_s) as usize {
        world.set_wrist_target(&tool);
        world.step();
    }
    let bottom = world.part_pose("obj2").expect("obj2").translation.z - 0.055;
    (bottom - tip, world.wrist_force())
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
    world.add_part(&block("b", false), &box_pose, &s);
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
    world.add_part(&part, &Isometry3::translation(0.5, 0.0, 0.3), &s);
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
        world.add_part(
            &block("w", false),
            &Isometry3::translation(0.5 + offset.x, offset.y, 0.3),
            &s,
        );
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
