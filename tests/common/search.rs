//! A pin-search scenario in the simulated cell, shared by the tests, the
//! benchmarks and `examples/capture.rs`: obj2 (one hole in its bottom, or
//! two 24 mm apart) is grasped, lifted and held above obj1's pin(s), off
//! their axes, pressed onto them, and a path is followed until the holes
//! drop over the pins.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use sigmatask::cell::description::PlacementDescription;
use sigmatask::cell::{
    CancelToken, Cell, CellDescription, CompliantPath, FeatureGeometry, FeatureShape, GripOutcome,
    GuardedMove, GuardedOutcome, PartGeometry, PathOutcome, StopCondition,
};

/// obj1 with one pin on its top and obj2 with one hole in its bottom.
pub fn parts() -> Vec<PartGeometry> {
    parts_with(1)
}

/// obj1 and obj2 with one pin and hole on the axis, or two 24 mm apart
/// along y.
pub fn parts_with(pins: usize) -> Vec<PartGeometry> {
    let ys: &[f64] = if pins == 1 { &[0.0] } else { &[-0.012, 0.012] };
    let block = |name: &str, fixed: bool, shape: FeatureShape, z: f64, radius: f64| {
        let prefix = if shape == FeatureShape::Pin { "p" } else { "h" };
        PartGeometry {
            name: name.to_string(),
            size: Vector3::new(0.02, 0.05, 0.11),
            fixed,
            features: ys
                .iter()
                .enumerate()
                .map(|(i, &y)| FeatureGeometry {
                    name: format!("{prefix}{}", i + 1),
                    shape,
                    position: Vector3::new(0.0, y, z),
                    radius,
                    length: 0.03,
                })
                .collect(),
            mesh: None,
        }
    };
    vec![
        block("obj1", true, FeatureShape::Pin, 0.055, 0.004),
        block("obj2", false, FeatureShape::Hole, -0.055, 0.0045),
    ]
}

fn down_at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// The cell with obj2 held and pressed onto the pin top, `offset` (m) off
/// the pin's axis along y. Returns the cell and the pin's xy.
pub fn pressed_on_the_pin(offset: f64, seed: u64) -> (Box<dyn Cell>, [f64; 2]) {
    pressed_on(&parts(), [0.0, offset], seed)
}

/// The cell with `parts`' obj2 held and pressed onto obj1's pins, `at` (m,
/// x and y) off their axes. Returns the cell and the (first) pin's xy.
pub fn pressed_on(parts: &[PartGeometry], at: [f64; 2], seed: u64) -> (Box<dyn Cell>, [f64; 2]) {
    let mut description = CellDescription::builtin();
    let exact = |part: &str, xy: [f64; 2]| PlacementDescription {
        part: part.to_string(),
        xy_m: xy,
        yaw_deg: 0.0,
        sigma_xy_m: 0.0,
        sigma_yaw_deg: 0.0,
    };
    let (pin, free) = ([0.5, -0.08], [0.5, 0.08]);
    description.placements = vec![exact("obj1", pin), exact("obj2", free)];
    let mut cell = sigmatask::cell::open(&description, seed).expect("the sim opens");
    cell.prepare(parts).expect("prepares");
    cell.move_to(&down_at(free[0], free[1], 0.2), 0.2, &CancelToken::new())
        .expect("above obj2");
    cell.move_to(&down_at(free[0], free[1], 0.03), 0.1, &CancelToken::new())
        .expect("around obj2");
    let grip = cell.close_gripper(0.03, 30.0).expect("closes");
    assert!(matches!(grip, GripOutcome::Holding { .. }), "{grip:?}");
    // obj2's bottom is 30 mm below the TCP; the pin tip is at 140 mm.
    cell.move_to(&down_at(free[0], free[1], 0.2), 0.1, &CancelToken::new())
        .expect("lifts");
    cell.move_to(
        &down_at(pin[0] + at[0], pin[1] + at[1], 0.175),
        0.1,
        &CancelToken::new(),
    )
    .expect("above the pin");
    let contact = cell
        .guarded_move(
            &GuardedMove {
                direction: -Vector3::z_axis(),
                travel: 0.02,
                speed: 0.005,
                stop: StopCondition::ForceAbove { newtons: 1.0 },
            },
            &CancelToken::new(),
        )
        .expect("descends");
    assert!(
        matches!(contact, GuardedOutcome::Contact { .. }),
        "{contact:?}"
    );
    (cell, pin)
}

/// An Archimedean spiral of `pitch` around `centre` out to `radius`.
pub fn spiral(centre: [f64; 2], pitch: f64, radius: f64) -> Vec<Point3<f64>> {
    let mut points = Vec::new();
    let mut angle: f64 = 0.0;
    loop {
        let r = pitch * angle / std::f64::consts::TAU;
        if r > radius {
            break;
        }
        points.push(Point3::new(
            centre[0] + r * angle.cos(),
            centre[1] + r * angle.sin(),
            0.0,
        ));
        // About 0.2 mm between waypoints.
        angle += (0.2e-3 / r.max(0.2e-3)).min(0.5);
    }
    points
}

/// Follows `path` pressing with `force` until the hole is found (a 0.4 mm
/// drop, SIMULATION.md's detector) or `timeout`.
pub fn search(
    cell: &mut dyn Cell,
    path: Vec<Point3<f64>>,
    force: f64,
    timeout: f64,
) -> PathOutcome {
    search_until(cell, path, force, timeout, 0.4e-3)
}

/// [`search`] with the depth drop that means found (m).
pub fn search_until(
    cell: &mut dyn Cell,
    path: Vec<Point3<f64>>,
    force: f64,
    timeout: f64,
    drop: f64,
) -> PathOutcome {
    let press = CompliantPath {
        waypoints_in_base: path,
        speed: 0.002,
        press_force: force,
        press_axis: -Vector3::z_axis(),
    };
    let stop = StopCondition::Any(vec![
        StopCondition::DepthDrop { metres: drop },
        StopCondition::Timeout { seconds: timeout },
    ]);
    cell.follow_compliant(&press, &stop, &CancelToken::new())
        .expect("follows")
}
