//! The grasp model against the simulated cell's physics, on the same
//! initial poses: what the quasi-static model predicts is what rapier does.
//! The honesty of grasped beliefs over 200 seeds runs in a release build
//! only (CI's release stage; `cargo test --release --test grasp`).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sigmatask::cell::description::PlacementDescription;
use sigmatask::cell::{
    CancelToken, Cell, CellDescription, FeatureGeometry, GripOutcome, PartGeometry,
};
use sigmatask::estimate::grasp::{SqueezeKind, SqueezeModel, planar_state};

#[path = "common/runs.rs"]
mod runs;

fn down_at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// Squeezes a 20 × 50 × 110 mm box standing at `yaw` (deg) and `(dx, dy)`
/// (m) from the jaws' centre; returns the box's planar state in the
/// gripper before, after, and the measured width.
fn squeeze_in_sim(yaw: f64, dx: f64, dy: f64) -> (Vector3<f64>, Vector3<f64>, f64) {
    let mut description = CellDescription::builtin();
    description.placements = vec![PlacementDescription {
        part: "b".to_string(),
        xy_m: [0.5 + dx, dy],
        yaw_deg: yaw,
        sigma_xy_m: 0.0,
        sigma_yaw_deg: 0.0,
    }];
    let geometry = PartGeometry {
        name: "b".to_string(),
        size: Vector3::new(0.02, 0.05, 0.11),
        fixed: false,
        features: Vec::<FeatureGeometry>::new(),
        mesh: None,
    };
    let mut cell = sigmatask::cell::open(&description, 1).expect("opens");
    cell.prepare(&[geometry]).expect("prepares");
    let grasp = down_at(0.5, 0.0, 0.03);
    let start = cell
        .truth()
        .and_then(|t| t.part_in_base("b"))
        .expect("truth");
    cell.move_to(&down_at(0.5, 0.0, 0.2), 0.1, &CancelToken::new())
        .expect("moves");
    cell.move_to(&grasp, 0.05, &CancelToken::new())
        .expect("moves");
    let grip = cell.close_gripper(0.03, 30.0).expect("no fault");
    let width = match grip {
        GripOutcome::Holding { width } | GripOutcome::Empty { width } => width,
    };
    let held = cell
        .truth()
        .and_then(|t| t.part_in_gripper("b"))
        .expect("held");
    (
        planar_state(&(grasp.inverse() * start)),
        planar_state(&held),
        width,
    )
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

#[test]
fn the_squeeze_model_predicts_the_sims_outcome() {
    let model = SqueezeModel::new(0.02, 0.05, 0.02, 0.8);
    // Away from the corner-on-pad boundary (≈ 46–50°), where the outcome
    // turns on details the model leaves to its noise.
    let cases = [
        (0.0, 0.0, 0.0, SqueezeKind::Aligned),
        (20.0, 0.005, 0.0, SqueezeKind::Aligned),
        (-25.0, -0.003, 0.002, SqueezeKind::Aligned),
        (10.0, 0.0, -0.004, SqueezeKind::Aligned),
        (40.0, 0.0, 0.005, SqueezeKind::Aligned), // pivots on one corner
        (35.0, -0.008, 0.0, SqueezeKind::Aligned), // turned by the first pad's push
        (65.0, -0.004, 0.003, SqueezeKind::Jammed),
        (62.0, 0.0, 0.0, SqueezeKind::Jammed),
        (75.0, 0.002, 0.0, SqueezeKind::Jammed),
    ];
    for (yaw, dx, dy, kind) in cases {
        let (before, after, width) = squeeze_in_sim(yaw, dx, dy);
        let predicted = model.squeeze(&before);
        let case = format!(
            "{yaw}° ({:.1}, {:.1}) mm: sim ({:.2} mm, {:.2} mm, {:.2}°, width {:.2} mm), model {:?} ({:.2} mm, {:.2} mm, {:.2}°, width {:.2} mm)",
            dx * 1e3,
            dy * 1e3,
            after.x * 1e3,
            after.y * 1e3,
            after.z.to_degrees(),
            width * 1e3,
            predicted.kind,
            predicted.state.x * 1e3,
            predicted.state.y * 1e3,
            predicted.state.z.to_degrees(),
            predicted.width * 1e3,
        );
        println!("{case}");
        assert_eq!(predicted.kind, kind, "{case}");
        // Width within the gripper's reading noise and a jammed box's creep.
        let width_tolerance = if kind == SqueezeKind::Jammed {
            1.5e-3
        } else {
            0.5e-3
        };
        assert!((predicted.width - width).abs() < width_tolerance, "{case}");
        let yaw_tolerance = if kind == SqueezeKind::Jammed {
            4.0
        } else {
            0.3
        };
        assert!(
            wrap(predicted.state.z - after.z).abs().to_degrees() < yaw_tolerance,
            "{case}"
        );
        assert!((predicted.state.x - after.x).abs() < 0.2e-3, "{case}");
        assert!((predicted.state.y - after.y).abs() < 1.5e-3, "{case}");
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release (CI's release stage): 200 seeds of the sim"
)]
fn grasped_beliefs_in_the_sim_are_honest() {
    // Over 200 seeded runs of locate + grasp in the built-in cell: the
    // closing direction's σ shrinks by at least 80 %, and the truth (the
    // box's pose in the hand) lies in the posterior's 95 % region
    // (χ²₆ ≤ 12.59) in 90–98 % of runs, its NEES averaging near 6.
    let runs: Vec<(f64, f64, f64)> = runs::traces("tests/data/exec/grasp.task", None, 200)
        .iter()
        .map(|trace| {
            let seed = trace.seed;
            assert!(
                trace.steps[1].outcome.is_ok(),
                "seed {seed}: {:?}",
                trace.steps[1].outcome
            );
            let before = &trace.steps[0].parts["obj2"];
            let after = &trace.steps[1].parts["obj2"];
            let shrink = 1.0 - after.sigma_part_frame.x_m / before.sigma_part_frame.x_m;
            (
                after.nees.expect("the sim knows the truth"),
                shrink,
                after.sigma_part_frame.x_m,
            )
        })
        .collect();
    let n = runs.len() as f64;
    let mean = runs.iter().map(|r| r.0).sum::<f64>() / n;
    let inside = runs.iter().filter(|r| r.0 <= 12.59).count() as f64 / n;
    let worst_shrink = runs.iter().map(|r| r.1).fold(f64::INFINITY, f64::min);
    let mean_sigma_x = runs.iter().map(|r| r.2).sum::<f64>() / n;
    println!(
        "grasp: mean NEES {mean:.2}; inside the 95 % region {:.1} %; σx after {:.3} mm; least shrink {:.1} %",
        inside * 100.0,
        mean_sigma_x * 1e3,
        worst_shrink * 100.0
    );
    assert!(worst_shrink >= 0.8, "shrink {worst_shrink}");
    assert!((0.90..=0.98).contains(&inside), "coverage {inside}");
    assert!((mean - 6.0).abs() < 1.0, "mean NEES {mean}");
}
