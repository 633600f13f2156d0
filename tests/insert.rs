//! The insertion step: end to end in the simulated cell, and its outcomes
//! on a scripted cell.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use sigmatask::cell::recorder::Recorder;
use sigmatask::cell::scripted::ScriptedCell;
use sigmatask::cell::{
    CallKind, CellDescription, GripOutcome, GuardedOutcome, Observation, PathOutcome, Wrench,
};
use sigmatask::exec::{ExecConfig, Refusal, RunOutcome, StepOutcome, run};
use std::path::Path;

#[path = "common/runs.rs"]
mod runs;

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

/// The insertion's record of a step.
fn insert_record(step: &sigmatask::exec::StepRecord) -> &sigmatask::record::InsertRecord {
    step.details.insert().expect("an insertion")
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

/// The insertion as a measurement (`exec/insert/fuse.rs`) reaches the
/// clamped target: over 100 seeds of `tasks/single_pin.task`, obj1's belief
/// after the insertion against the sim's truth has a mean NEES within 2σ of
/// a mean of 100 χ²₆ (5.31–6.69) and 90–98 % inside its 95 % region. With
/// the rim's σ = c/√2 per axis taken before the disc's c/2, the mean was
/// 5.25 (its x axis's (err/σ)² 0.50).
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "run in release (CI's release stage): 100 seeds of the sim"
)]
fn the_insertion_fuses_honestly_into_the_clamped_target() {
    let traces = runs::traces("tasks/single_pin.task", None, 100);
    let nees: Vec<f64> = traces
        .iter()
        .map(|trace| {
            assert_eq!(trace.outcome, RunOutcome::Succeeded, "seed {}", trace.seed);
            let insert = trace
                .steps
                .iter()
                .find(|s| s.details.insert().is_some())
                .expect("the insertion");
            insert.parts["obj1"].nees.expect("the sim knows the truth")
        })
        .collect();
    let mean = nees.iter().sum::<f64>() / nees.len() as f64;
    let inside = nees.iter().filter(|&&e| e < 12.592).count() as f64 / nees.len() as f64;
    println!(
        "single_pin, 100 seeds: obj1 after the insertion NEES {mean:.2} / 6, {:.0} % inside",
        inside * 100.0
    );
    assert!((5.31..=6.69).contains(&mean), "mean NEES {mean}");
    assert!((0.90..=0.98).contains(&inside), "inside {inside}");
}

#[test]
fn double_pin_runs_end_to_end_in_the_sim() {
    // Seed 10 is one whose holes the single pin's 0.7 mm spacing passed over.
    let trace = run_in_sim(&compiled("tasks/double_pin.task"), 10);
    assert_eq!(trace.outcome, RunOutcome::Succeeded, "{}", trace.table());
    let insert = trace.steps.last().expect("the insertion");
    let second = insert_record(insert).second_pin.as_ref().expect("two pins");
    let reach = second.reach_m;
    assert!(reach < 0.5e-3, "{reach}");
    // The truth's misalignment lies inside the bound.
    let truth = second.true_misalignment_m.expect("the sim knows");
    let t = (truth[0].powi(2) + truth[1].powi(2)).sqrt();
    assert!(t < reach, "{t} vs {reach}");
}

/// `tasks/double_pin.task` without its touch, in the cell `cell` (under
/// `tasks/cells/`), run with `seed`.
fn double_pin_untouched_in(cell: &Path, seed: u64) -> sigmatask::exec::Trace {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/double_pin.task");
    let source = std::fs::read_to_string(&path)
        .expect("task")
        .replace("touch localize obj1 touches=6\n", "");
    let compiled = sigmatask::compile_in(&source, Some(&path), Some(cell));
    assert!(
        compiled.diagnostics.is_empty(),
        "{:?}",
        compiled.diagnostics
    );
    run_in_sim(&compiled, seed)
}

#[test]
fn a_misalignment_no_turn_can_close_is_refused_before_moving() {
    // The rough camera's 5°, no touch and no table stated (a table would
    // set the tilts): tilted that much, the second pin can be 0.8 mm off
    // its hole along the line between the pins, which no turn about the
    // first pin's axis closes. The step says so before the part moves.
    let rough = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/cells/rough_camera.toml");
    let text = std::fs::read_to_string(&rough).expect("cell");
    let start = text.find("[table]").expect("the cell states its table");
    let end = start + text[start..].find("\n\n").expect("a blank line after it");
    let cell =
        std::env::temp_dir().join(format!("rough_camera_no_table_{}.toml", std::process::id()));
    std::fs::write(&cell, format!("{}{}", &text[..start], &text[end..])).expect("written");
    let trace = double_pin_untouched_in(&cell, 2);
    let _ = std::fs::remove_file(&cell);
    let insert = trace.steps.last().expect("steps");
    assert_eq!(insert.verb, "insert");
    match &insert.outcome {
        StepOutcome::Refused {
            reason:
                Refusal::MisalignedAlongPinLine {
                    reach_m,
                    clearance_m,
                    ..
                },
        } => assert!(reach_m > clearance_m, "{reach_m} {clearance_m}"),
        other => panic!("{other:?}"),
    }
    let record = insert_record(insert);
    assert!(record.second_pin.as_ref().expect("two pins").reach_m > 0.5e-3);
    assert!(record.search_time_s.is_none());
}

#[test]
fn a_rotation_search_of_too_many_turns_is_refused_with_what_would_help() {
    // The overhead camera with 5° about the vertical: ±2σ in 1.2° steps is
    // 17 turns of the pattern.
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/cells/overhead.toml");
    let text = std::fs::read_to_string(&base).expect("cell").replace(
        "rotation_sigma_rad = [0.003, 0.003, 0.02]",
        "rotation_sigma_rad = [0.003, 0.003, 0.087]",
    );
    let cell = std::env::temp_dir().join(format!("sigmatask-wide-yaw-{}.toml", std::process::id()));
    std::fs::write(&cell, text).expect("writes");
    let trace = double_pin_untouched_in(&cell, 3);
    let _ = std::fs::remove_file(&cell);
    let insert = trace.steps.last().expect("steps");
    match &insert.outcome {
        StepOutcome::Refused {
            reason: reason @ Refusal::TooManyTurns { turns, max, .. },
        } => {
            assert!(turns > max, "{turns} {max}");
            assert!(reason.to_string().contains("touch localize"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    let turns = insert_record(insert)
        .second_pin
        .as_ref()
        .and_then(|p| p.rotation_search.as_ref())
        .expect("the plan")
        .turns_rad
        .len();
    assert!(turns > 15, "{turns}");
}

#[test]
fn the_second_pin_is_found_by_turning_about_the_first() {
    // Seed 129 of `tasks/double_pin_rotation.task`: obj1's true angle puts
    // the second pin 1.07 mm off its hole once the first is found (2.5° at
    // 24 mm), beyond what the pattern at the belief's mean catches even
    // with the first pin anywhere in its clearance (seed 21, 0.9 mm off,
    // went in at the mean once a sliding bore dropped where it should).
    let trace = run_in_sim(&compiled("tasks/double_pin_rotation.task"), 129);
    assert_eq!(trace.outcome, RunOutcome::Succeeded, "{}", trace.table());
    let insert = trace.steps.last().expect("the insertion");
    let d = insert_record(insert);
    let second = d.second_pin.as_ref().expect("two pins");
    let plan = second.rotation_search.as_ref().expect("a rotation search");
    let turns = &plan.turns_rad;
    // ±2σ of 1.15° in steps of 0.5 mm / 24 mm: five turns, the mean first,
    // then alternately either side.
    assert_eq!(turns.len(), 5, "{turns:?}");
    let step = plan.step_rad;
    assert!((step - 0.5 / 24.0).abs() < 1e-9, "{step}");
    for pair in [(1, 0), (0, 2), (3, 1), (2, 4)] {
        assert!(
            (turns[pair.0] - turns[pair.1] + step).abs() < 1e-9,
            "{turns:?}"
        );
    }
    let passes = plan.passes.expect("passes");
    assert!(passes >= 2, "{passes}");
    // The turn it went in at leaves the second pin within two clearances
    // (the first may sit anywhere within its own).
    let found = plan.found_at_turn_rad.expect("found");
    let truth = second.true_misalignment_m.expect("the sim knows");
    // The pins lie along +y: a turn a moves the second hole by −a L in x.
    let residual = truth[0] - found * 0.024;
    assert!(residual.abs() < 1.0e-3, "{residual}");
    // Depth reached, and the figures of the search reported.
    let depth = d.depth_m.expect("depth");
    assert!(depth + d.depth_tolerance_m.expect("tolerance") >= 0.03);
    // The bound of the search that ran is the joint one, over (offset, turn).
    let bound = d.lower_bound_offset_turn_s.expect("bound");
    assert_eq!(d.lower_bound_s(), Some(bound));
    let predicted = d.predicted_expected_time_s.expect("predicted");
    assert!(bound > 0.0 && bound < predicted, "{bound} {predicted}");
    // The time model the prediction uses accounts for the search that ran:
    // its path at the path speed and a reposition between turns. Measured
    // 1.08× (the rest: a caught rim's lift-off and each pass's press
    // settling); a reposition of the approach's gap up and down alone, as
    // the prediction had before it counted the lift, the minimum-jerk moves
    // and the arm's rests, made it 1.28×.
    let path = d.path_length_m.expect("path") / sigmatask::check::defaults::INSERT_SPEED;
    let reposition = plan.reposition_s.expect("reposition") * (passes - 1) as f64;
    let took = d.search_time_s.expect("time") / (path + reposition);
    assert!((1.0..1.15).contains(&took), "{took:.3}×");
}

#[test]
fn a_run_cancelled_from_another_thread_ends_cancelled_with_its_partial_trace() {
    // The token is cancelled while the run is under way; the motion in
    // progress stops, the step that was running ends `Cancelled`, no step
    // runs after it, and the trace holds the steps so far.
    let compiled = compiled("tasks/single_pin.task");
    let task = compiled.task.as_ref().expect("checks");
    let mut cell = sigmatask::cell::open(&compiled.cell, 1).expect("opens");
    let config = ExecConfig {
        seed: 1,
        ..Default::default()
    };
    let canceller = {
        let cancel = config.cancel.clone();
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(300));
            cancel.cancel();
        })
    };
    let trace = run(task, &compiled.cell, &mut cell, &config).expect("runs");
    canceller.join().expect("the canceller ends");
    assert_eq!(trace.outcome, RunOutcome::Cancelled, "{}", trace.table());
    let last = trace.steps.last().expect("a step ran");
    assert_eq!(last.outcome, StepOutcome::Cancelled);
    assert!(trace.steps.len() < task.steps.len() || last.index + 1 == task.steps.len());
    assert!(
        trace.steps[..trace.steps.len() - 1]
            .iter()
            .all(|s| s.outcome.is_ok())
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
        let d = insert_record(insert);
        let w = d.spacing_m.expect("spacing");
        assert!(d.pattern.expect("a pattern").largest_gap_m <= w / 2.0 + 1e-9);
        assert!(d.search_time_s.expect("time") > 0.0);
        assert!(d.lower_bound_offset_turn_s.is_none());
        // Home: within the tolerance of the hole's 30 mm depth.
        let depth = d.depth_m.expect("depth");
        let tolerance = d.depth_tolerance_m.expect("tolerance");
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
