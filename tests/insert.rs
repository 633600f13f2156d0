//! The insertion step: end to end in the simulated cell, and its outcomes
//! on a scripted cell.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use sigmatask::cell::recorder::Recorder;
use sigmatask::cell::scripted::ScriptedCell;
use sigmatask::cell::{
    CallKind, CellDescription, GripOutcome, GuardedOutcome, Observation, PathOutcome, Wrench,
};
use sigmatask::exec::{ExecConfig, RunOutcome, StepOutcome, run};
use std::path::Path;

fn compiled(relative: &str) -> sigmatask::Compiled {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(relative);
    let source = std::fs::read_to_string(&path).expect("task");
    let compiled = sigmatask::compile(&source, Some(&path));
    assert!(
        compiled.diagnostics.is_empty(),
        "{:?}",
        compiled.diagnostics
    );
    compiled
}

/// A compiled task's run in its sim cell with `seed`.
fn run_in_sim(compiled: &sigmatask::Compiled, seed: u64) -> sigmatask::exec::Trace {
    let task = compiled.task.as_ref().expect("checks");
    let mut cell = sigmatask::cell::open(&compiled.cell, seed).expect("opens");
    let config = ExecConfig {
        seed,
        ..Default::default()
    };
    run(task, &compiled.cell, &mut cell, &config).expect("runs")
}

#[test]
fn double_pin_runs_end_to_end_in_the_sim() {
    // Seed 10 is one whose holes the single pin's 0.7 mm spacing passed over.
    let trace = run_in_sim(&compiled("tasks/double_pin.task"), 10);
    assert_eq!(trace.outcome, RunOutcome::Succeeded, "{}", trace.table());
    let insert = trace.steps.last().expect("the insertion");
    let second = &insert.details["second_pin"];
    let reach = second["reach_m"].as_f64().expect("reach");
    assert!(reach < 0.5e-3, "{reach}");
    // The truth's misalignment lies inside the bound.
    let truth = second["true_misalignment_m"]
        .as_array()
        .expect("the sim knows");
    let t = (truth[0].as_f64().unwrap().powi(2) + truth[1].as_f64().unwrap().powi(2)).sqrt();
    assert!(t < reach, "{t} vs {reach}");
}

#[test]
fn a_rotation_the_clearance_cannot_absorb_is_refused_before_moving() {
    // The rough camera's 5° and no touch: the second pin could be far from
    // its hole when the first is found; the rotation search is not in this
    // build, and the step says so before the part moves.
    let source = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/double_pin.task"),
    )
    .expect("task")
    .replace("touch localize obj1 touches=6\n", "");
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/double_pin.task");
    let cell = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/cells/rough_camera.toml");
    let compiled = sigmatask::compile_in(&source, Some(&path), Some(&cell));
    let task = compiled.task.as_ref().expect("checks");
    let mut sim = sigmatask::cell::open(&compiled.cell, 2).expect("opens");
    let trace = run(
        task,
        &compiled.cell,
        &mut sim,
        &ExecConfig {
            seed: 2,
            ..Default::default()
        },
    )
    .expect("runs");
    let insert = trace.steps.last().expect("steps");
    assert_eq!(insert.verb, "insert");
    match &insert.outcome {
        StepOutcome::NotAvailable { what } => assert!(what.contains("rotation search"), "{what}"),
        other => panic!("{other:?}"),
    }
    assert!(
        insert.details["second_pin"]["reach_m"]
            .as_f64()
            .expect("reach")
            > 0.5e-3
    );
}

#[test]
fn single_pin_runs_end_to_end_in_the_sim() {
    let compiled = compiled("tasks/single_pin.task");
    for seed in [1, 4] {
        let trace = run_in_sim(&compiled, seed);
        assert_eq!(trace.outcome, RunOutcome::Succeeded, "{}", trace.table());
        let insert = trace
            .steps
            .iter()
            .find(|s| s.verb == "insert")
            .expect("insert");
        let d = &insert.details;
        let w = d["spacing_m"].as_f64().expect("spacing");
        assert!(d["pattern"]["largest_gap_m"].as_f64().expect("gap") <= w / 2.0 + 1e-9);
        assert!(d["search_time_s"].as_f64().expect("time") < 120.0);
        // Home: within the tolerance of the hole's 30 mm depth.
        let depth = d["depth_m"].as_f64().expect("depth");
        let tolerance = d["depth_tolerance_m"].as_f64().expect("tolerance");
        assert!(depth + tolerance >= 0.03, "{depth}");
    }
}

/// Poses seen by the built-in camera for parts standing at `xy`.
fn seen(description: &CellDescription, x: f64, y: f64) -> Observation {
    let camera = description.cameras[0]
        .base_from_camera
        .as_ref()
        .expect("pose")
        .isometry();
    let part = Isometry3::translation(x, y, 0.055);
    Observation::Pose {
        camera_from_part: camera.inverse() * part,
        cov_rot: Matrix3::identity() * 2e-5,
        cov_trans: Matrix3::identity() * 2e-6,
    }
}

#[test]
fn a_pattern_followed_to_its_end_is_a_hole_not_found_with_the_mass_it_covered() {
    let compiled = compiled("tasks/single_pin.task");
    let task = compiled.task.as_ref().expect("checks");
    let description = CellDescription::builtin();
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let held = Isometry3::from_parts(Translation3::new(0.5, 0.08, 0.0367), down);
    let over_pin = Isometry3::from_parts(Translation3::new(0.5, -0.08, 0.18), down);
    let scripted = ScriptedCell::new()
        .with_observation("obj1", seen(&description, 0.5, -0.08))
        .with_observation("obj2", seen(&description, 0.5, 0.08))
        .with_grip(GripOutcome::Holding { width: 0.01996 })
        .with_tool_pose(held)
        .with_guarded(GuardedOutcome::Contact {
            base_from_tool: over_pin,
            wrench: Wrench::zero(),
            travelled: 0.005,
        })
        .with_path(PathOutcome::Completed {
            base_from_tool: over_pin,
        });
    let mut cell = Recorder::new(scripted);
    let trace = run(task, &description, &mut cell, &ExecConfig::default()).expect("runs");
    let insert = trace
        .steps
        .iter()
        .find(|s| s.verb == "insert")
        .expect("insert");
    let StepOutcome::HoleNotFound { covered_mass } = insert.outcome else {
        panic!("{:?}", insert.outcome);
    };
    // coverage=3σ of a 2-D Gaussian holds 1 − e^(−9/2) = 98.9 % of it.
    assert!((covered_mass - 0.989).abs() < 0.01, "{covered_mass}");
    assert_eq!(trace.outcome, RunOutcome::StepFailed);
    // The search was the last command: no push, no release.
    let last = cell.records().last().expect("calls").call;
    assert_eq!(last, CallKind::FollowCompliant);
}
