//! Runs under random faults (`--faults P`): every run ends with its partial
//! trace and an outcome naming the fault, and nothing is commanded after
//! the faulty call.

use rayon::prelude::*;
use sigmatask::cell::faults::FaultInjector;
use sigmatask::cell::recorder::Recorder;
use sigmatask::exec::{ExecConfig, RunOutcome, StepOutcome};
use std::path::Path;

#[test]
fn a_fault_ends_the_run_there_with_its_partial_trace() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("tasks/single_pin.task");
    let source = std::fs::read_to_string(&path).expect("task");
    let compiled = sigmatask::compile(&source, Some(&path));
    let faulted: Vec<bool> = (0..24u64)
        .into_par_iter()
        .map(|seed| {
            let sim = sigmatask::cell::open(&compiled.cell, seed).expect("opens");
            let mut cell = Recorder::new(FaultInjector::new(sim).random(0.08, seed));
            let config = ExecConfig {
                seed,
                ..ExecConfig::default()
            };
            let run = compiled.run(&mut cell, &config).expect("runs");
            let injected = cell.inner().hook().injected();
            let records = cell.records();
            let first_error = records
                .iter()
                .position(|r| r.response.get("error").is_some());
            match first_error {
                None => {
                    assert_eq!(injected, 0, "seed {seed}");
                    assert_eq!(run.trace.outcome, RunOutcome::Succeeded, "seed {seed}");
                    false
                }
                Some(at) => {
                    assert_eq!(injected, 1, "seed {seed}: the run went on after a fault");
                    assert_eq!(
                        at + 1,
                        records.len(),
                        "seed {seed}: calls after the faulty one"
                    );
                    assert_eq!(run.trace.outcome, RunOutcome::StepFailed, "seed {seed}");
                    let last = run.trace.steps.last().expect("a step");
                    assert!(
                        matches!(last.outcome, StepOutcome::CellFault { .. }),
                        "seed {seed}: {:?}",
                        last.outcome
                    );
                    true
                }
            }
        })
        .collect();
    let n = faulted.iter().filter(|f| **f).count();
    assert!(
        (4..24).contains(&n),
        "{n} of 24 runs faulted at p = 0.08 per call"
    );
}
