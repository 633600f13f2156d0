//! Measures the capture width of the compliant search in the simulated cell:
//! straight passes at a lateral offset from the hole, pressed at 10 N and
//! followed at 2 mm/s, caught when the depth drops by 1 mm (the executor's
//! detector). One pin (obj1 with one pin, obj2 with one hole), or two 24 mm
//! apart. Passes run along x (across the pins' line) and along y (along it).
//!
//! ```sh
//! cargo run --release --example capture            # one pin and two
//! ```
//!
//! The `[search] capture_ratio` of the cell files comes from such passes.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use sigmatask::cell::description::PlacementDescription;
use sigmatask::cell::{
    CancelToken, CellDescription, CompliantPath, FeatureGeometry, FeatureShape, GuardedMove,
    GuardedOutcome, PartGeometry, PathOutcome, StopCondition, StopReason,
};

fn parts(pins: usize) -> Vec<PartGeometry> {
    let ys: &[f64] = if pins == 1 { &[0.0] } else { &[-0.012, 0.012] };
    let features = |shape: FeatureShape, z: f64, radius: f64| {
        ys.iter()
            .enumerate()
            .map(|(i, &y)| FeatureGeometry {
                name: format!(
                    "{}{}",
                    if shape == FeatureShape::Pin { "p" } else { "h" },
                    i + 1
                ),
                shape,
                position: Vector3::new(0.0, y, z),
                radius,
                length: 0.03,
            })
            .collect()
    };
    vec![
        PartGeometry {
            name: "obj1".into(),
            size: Vector3::new(0.02, 0.05, 0.11),
            fixed: true,
            features: features(FeatureShape::Pin, 0.055, 0.004),
        },
        PartGeometry {
            name: "obj2".into(),
            size: Vector3::new(0.02, 0.05, 0.11),
            fixed: false,
            features: features(FeatureShape::Hole, -0.055, 0.0045),
        },
    ]
}

fn down_at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// Whether a straight pass `offset` (m) off the holes' axes, along x or y,
/// drops into the holes.
fn caught(pins: usize, along_x: bool, offset: f64, seed: u64) -> Result<bool, String> {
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
    let mut cell = sigmatask::cell::open(&description, seed).map_err(|e| e.to_string())?;
    let e = |e: sigmatask::cell::CellError| e.to_string();
    cell.prepare(&parts(pins)).map_err(e)?;
    cell.move_to(&down_at(free[0], free[1], 0.2), 0.2)
        .map_err(e)?;
    cell.move_to(&down_at(free[0], free[1], 0.03), 0.1)
        .map_err(e)?;
    cell.close_gripper(0.03, 30.0).map_err(e)?;
    cell.move_to(&down_at(free[0], free[1], 0.2), 0.1)
        .map_err(e)?;
    // The pass: 3 mm either side of the holes, `offset` across.
    let (start, end) = if along_x {
        (
            [pin[0] - 0.003, pin[1] + offset],
            [pin[0] + 0.003, pin[1] + offset],
        )
    } else {
        (
            [pin[0] + offset, pin[1] - 0.003],
            [pin[0] + offset, pin[1] + 0.003],
        )
    };
    cell.move_to(&down_at(start[0], start[1], 0.175), 0.1)
        .map_err(e)?;
    let contact = cell
        .guarded_move(&GuardedMove {
            direction: -Vector3::z_axis(),
            travel: 0.02,
            speed: 0.005,
            stop: StopCondition::ForceAbove { newtons: 2.0 },
        })
        .map_err(e)?;
    if !matches!(contact, GuardedOutcome::Contact { .. }) {
        return Err("no contact".into());
    }
    let waypoints = (0..=60)
        .map(|i| {
            let f = i as f64 / 60.0;
            Point3::new(
                start[0] + (end[0] - start[0]) * f,
                start[1] + (end[1] - start[1]) * f,
                0.0,
            )
        })
        .collect();
    let path = CompliantPath {
        waypoints_in_base: waypoints,
        speed: 0.002,
        press_force: 10.0,
        press_axis: -Vector3::z_axis(),
    };
    let stop = StopCondition::Any(vec![
        StopCondition::DepthDrop { metres: 1e-3 },
        StopCondition::Timeout { seconds: 10.0 },
    ]);
    let outcome = cell
        .follow_compliant(&path, &stop, &CancelToken::new())
        .map_err(e)?;
    Ok(matches!(
        outcome,
        PathOutcome::Stopped {
            reason: StopReason::DepthDrop { .. },
            ..
        }
    ))
}

fn main() {
    let offsets = [0.0, 0.2, 0.3, 0.4, 0.5, 0.6];
    println!(
        "pins  pass     offset mm: {}",
        offsets.map(|o| format!("{o:>5.1}")).join("")
    );
    for pins in [1, 2] {
        for along_x in [true, false] {
            let row: Vec<String> = offsets
                .iter()
                .map(|&o| {
                    let hits = (0..3)
                        .filter(|&seed| caught(pins, along_x, o * 1e-3, seed) == Ok(true))
                        .count();
                    format!("{:>5}", format!("{hits}/3"))
                })
                .collect();
            let pass = if along_x { "along x" } else { "along y" };
            println!("{pins:>4}  {pass}  caught:    {}", row.join(""));
        }
    }
}
