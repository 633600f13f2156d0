//! The executor end to end on scripted cells: beliefs computed by hand, the
//! trace against its schema, faults at every step kind, and the CLI's `run`
//! and `test`.

use nalgebra::{Isometry3, Matrix3, Vector3};
use sigmatask::cell::faults::FaultInjector;
use sigmatask::cell::recorder::Recorder;
use sigmatask::cell::scripted::ScriptedCell;
use sigmatask::cell::{CallKind, Cell, CellDescription, CellError, Observation};
use sigmatask::exec::{ExecConfig, RunOutcome, StepOutcome, Trace, preflight, run};
use std::path::Path;

fn bench_task() -> (sigmatask::Compiled, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/exec/locate.task");
    let source = std::fs::read_to_string(&path).expect("fixture");
    let compiled = sigmatask::compile(&source, Some(&path));
    assert!(
        compiled.diagnostics.is_empty(),
        "{:?}",
        compiled.diagnostics
    );
    (compiled, source)
}

fn bench_cell(description: &CellDescription) -> Box<dyn Cell> {
    sigmatask::cell::open(description, 0).expect("the scripted bench opens")
}

fn run_bench(cell: &mut dyn Cell) -> Trace {
    let (compiled, _) = bench_task();
    let task = compiled.task.as_ref().expect("checks");
    run(task, &compiled.cell, cell, &ExecConfig::default()).expect("runs")
}

#[test]
fn locate_beliefs_are_exactly_the_hand_computed_ones() {
    let (compiled, _) = bench_task();
    let mut cell = bench_cell(&compiled.cell);
    let trace = run_bench(&mut cell);
    assert_eq!(trace.outcome, RunOutcome::Succeeded, "{}", trace.table());
    let obj1 = &trace.steps[0].parts["obj1"];
    // Camera in base: identity rotation at (0.7, 0, 0.7), Σ_R = Σ_t = 1e-6 I.
    // Part in camera: (0, 0, 1), Σ_R = 4e-6 I, Σ_t = diag(1e-8, 1e-8, 4e-8).
    // Σ_R = 1e-6 I + 4e-6 I; Σ_t = 1e-6 I + diag(1e-8, 1e-8, 4e-8)
    //   + [l]x (1e-6 I) [l]xᵀ with the lever l = (0, 0, 1): 1e-6 diag(1, 1, 0).
    let expected_rot = Matrix3::identity() * 5e-6;
    let expected_trans = Matrix3::from_diagonal(&Vector3::new(2.01e-6, 2.01e-6, 1.04e-6));
    for i in 0..3 {
        for j in 0..3 {
            assert!((obj1.cov_rot_part_frame[i][j] - expected_rot[(i, j)]).abs() < 1e-18);
            assert!((obj1.cov_trans_part_frame[i][j] - expected_trans[(i, j)]).abs() < 1e-18);
        }
    }
    assert_eq!(obj1.mean.xyz_m, [0.7, 0.0, 1.7]);
    // The script's truth is 0.5 mm off in x: NEES = 0.0005² / 2.01e-6.
    let nees = obj1.nees.expect("the script knows the truth");
    assert!((nees - 0.0005f64.powi(2) / 2.01e-6).abs() < 1e-12, "{nees}");
    assert_eq!(obj1.nees_dof, Some(6));
    // obj2 is turned 90° about z: its own x is the camera's y.
    let obj2 = &trace.steps[1].parts["obj2"];
    // In camera axes Σ_t = diag(4e-8, 1e-8, 1e-8); the part's x is the camera's y.
    // Lever l = (0.1, 0, 1): [l]x (1e-6 I) [l]xᵀ = 1e-6 (|l|² I − l lᵀ), so
    // yy = 1.01e-6 and xx = 1e-6. Part x = base y: 1e-6 + 1e-8 + 1.01e-6;
    // part y = base −x: 1e-6 + 4e-8 + 1e-6.
    assert!((obj2.cov_trans_part_frame[0][0] - (1e-6 + 1e-8 + 1.01e-6)).abs() < 1e-15);
    assert!((obj2.cov_trans_part_frame[1][1] - (1e-6 + 4e-8 + 1e-6)).abs() < 1e-15);
}

/// `docs/trace.schema.json` is generated from the trace's types: this test
/// fails when the two differ. `SIGMATASK_BLESS=1 cargo test --test exec`
/// (or `sigmatask schema > docs/trace.schema.json`) writes it anew.
#[test]
fn the_schema_in_docs_is_the_one_the_types_generate() {
    let generated = sigmatask::exec::Trace::json_schema();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/trace.schema.json");
    if std::env::var_os("SIGMATASK_BLESS").is_some() {
        std::fs::write(&path, &generated).expect("writes the schema");
    }
    let written = std::fs::read_to_string(&path).expect("docs/trace.schema.json");
    assert!(
        written == generated,
        "docs/trace.schema.json differs from the trace's types: run `SIGMATASK_BLESS=1 cargo test --test exec`"
    );
}

#[test]
fn the_trace_validates_against_its_schema() {
    let (compiled, _) = bench_task();
    let mut cell = bench_cell(&compiled.cell);
    let trace = run_bench(&mut cell);
    let schema: serde_json::Value =
        serde_json::from_str(include_str!("../docs/trace.schema.json")).expect("schema is JSON");
    let validator = jsonschema::validator_for(&schema).expect("a valid schema");
    let instance: serde_json::Value =
        serde_json::from_str(&trace.to_json()).expect("trace is JSON");
    let errors: Vec<String> = validator
        .iter_errors(&instance)
        .map(|e| format!("{e} at {}", e.instance_path))
        .collect();
    assert!(errors.is_empty(), "{errors:#?}");
    // The schema is strict enough to reject a wrong trace.
    let mut broken = instance.clone();
    broken["steps"][0]["parts"]["obj1"]["frame"] = serde_json::json!("table");
    assert!(!validator.is_valid(&broken));
}

#[test]
fn a_fault_at_locate_stops_the_run_with_the_partial_trace_and_no_further_calls() {
    let (compiled, _) = bench_task();
    let task = compiled.task.as_ref().expect("checks");
    for nth in 1..=2 {
        let error = CellError::Device {
            message: "camera unplugged".to_string(),
        };
        let faulty =
            FaultInjector::new(bench_cell(&compiled.cell)).fail(CallKind::Observe, nth, error);
        let mut cell = Recorder::new(faulty);
        let trace = run(task, &compiled.cell, &mut cell, &ExecConfig::default()).expect("runs");
        assert_eq!(trace.outcome, RunOutcome::StepFailed);
        assert_eq!(trace.steps.len(), nth, "the trace stops at the faulty step");
        assert!(matches!(
            &trace.steps[nth - 1].outcome,
            StepOutcome::CellFault { error: CellError::Device { message } } if message == "camera unplugged"
        ));
        // The successful earlier step kept its belief.
        if nth == 2 {
            assert!(trace.steps[1].parts.contains_key("obj1"));
            assert!(!trace.steps[1].parts.contains_key("obj2"));
        }
        // The faulty call is the last one the cell saw (after `prepare`).
        let records = cell.records();
        assert_eq!(records[0].call, CallKind::Prepare);
        assert_eq!(records.len(), nth + 1, "no call after the fault");
        assert!(
            records
                .last()
                .is_some_and(|r| r.response.get("error").is_some())
        );
        // Expectations on the steps that did not run fail, they do not vanish.
        assert!(trace.expectations.iter().any(|e| !e.passed));
    }
}

#[test]
fn an_expectation_that_does_not_hold_fails_the_run() {
    let source = "task t\npart a = box(20 mm, 50 mm, 110 mm)\nlocate a via camera\nexpect a after locate: sigma(x) <= 1 mm\n";
    let compiled = sigmatask::compile(source, None);
    let task = compiled.task.expect("checks");
    let seen = Observation::Pose {
        camera_from_part: Isometry3::translation(0.0, 0.0, 1.0),
        cov_rot: Matrix3::identity() * 1e-6,
        cov_trans: Matrix3::identity() * 4e-6,
    };
    let mut cell = ScriptedCell::new().with_observation("a", seen);
    let trace = run(&task, &compiled.cell, &mut cell, &ExecConfig::default()).expect("runs");
    assert_eq!(trace.outcome, RunOutcome::ExpectationFailed);
    let measured = trace.expectations[0].measured.expect("measured");
    assert!(measured > 2e-3, "σx ≥ the camera's own 2 mm: {measured}");
}

#[test]
fn steps_whose_estimators_have_not_landed_are_refused_before_anything_moves() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks/double_pin.task");
    let source = std::fs::read_to_string(&path).expect("task");
    let compiled = sigmatask::compile(&source, Some(&path));
    let task = compiled.task.expect("checks");
    let refused: Vec<&str> = preflight(&task)
        .iter()
        .filter_map(|d| d.primary_span())
        .map(|s| {
            source[s.start..s.end]
                .split_whitespace()
                .next()
                .unwrap_or("")
        })
        .collect();
    // Every step of the paper's double-pin task runs in this build; the
    // rotation search is decided at run time, from the beliefs.
    assert!(refused.is_empty(), "{refused:?}");
}

#[test]
fn run_is_reproducible_from_its_seed() {
    let (compiled, _) = bench_task();
    let a = run_bench(&mut bench_cell(&compiled.cell)).to_json();
    let b = run_bench(&mut bench_cell(&compiled.cell)).to_json();
    // Compute times differ between runs; everything else is identical.
    let strip = |s: &str| -> String {
        s.lines()
            .filter(|l| !l.contains("compute_time_s") && !l.contains("cell_wall_time_s"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(strip(&a), strip(&b));
}
