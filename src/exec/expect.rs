//! Expectations, evaluated on the trace after a run: σ and shrinks on the
//! part-frame covariances, and step outcomes.

use super::trace::{ExpectationRecord, StepRecord};
use crate::check::{Axis, Expectation, ExpectationKind, Measure, Task};

fn axis_index(axis: Axis) -> usize {
    if axis.is_rotation() {
        3 + axis.index()
    } else {
        axis.index()
    }
}

/// Evaluates every expectation of the task on the steps that ran.
pub fn evaluate(task: &Task, steps: &[StepRecord]) -> Vec<ExpectationRecord> {
    task.expectations
        .iter()
        .map(|e| evaluate_one(task, e, steps))
        .collect()
}

fn evaluate_one(task: &Task, expectation: &Expectation, steps: &[StepRecord]) -> ExpectationRecord {
    let record = |passed, measured, note: Option<String>| ExpectationRecord {
        text: expectation.text.clone(),
        line: expectation.line,
        passed,
        measured,
        note,
        min_pass_rate: expectation.min_pass_rate,
    };
    let ran = |step: usize| steps.iter().find(|s| s.index == step);
    match &expectation.kind {
        ExpectationKind::Succeeds { step } => match ran(*step) {
            Some(s) => record(
                s.outcome.is_ok(),
                None,
                (!s.outcome.is_ok()).then(|| s.outcome.word().to_string()),
            ),
            None => record(false, None, Some("the step did not run".to_string())),
        },
        ExpectationKind::Belief {
            part,
            step,
            measure,
            comparison,
            bound,
        } => {
            let name = &task.parts[*part].name;
            let Some(after_step) = ran(*step) else {
                return record(false, None, Some("the step did not run".to_string()));
            };
            let Some(after) = after_step.parts.get(name) else {
                return record(
                    false,
                    None,
                    Some(format!("no belief about {name} after the step")),
                );
            };
            // The belief before the step: after the previous step that ran.
            let before = steps
                .iter()
                .rfind(|s| s.index < *step)
                .and_then(|s| s.parts.get(name));
            let measured = match measure {
                Measure::Sigma(axis) => Some(after.sigma_part_frame.get(axis_index(*axis))),
                Measure::Shrink(axis) => before.and_then(|b| {
                    let (sa, sb) = (
                        after.sigma_part_frame.get(axis_index(*axis)),
                        b.sigma_part_frame.get(axis_index(*axis)),
                    );
                    (sb > 0.0).then(|| 1.0 - sa / sb)
                }),
                Measure::ShrinkVolume => before
                    .filter(|b| b.volume > 0.0)
                    .map(|b| 1.0 - after.volume / b.volume),
            };
            match measured {
                Some(value) => record(comparison.holds(value, *bound), Some(value), None),
                None => record(
                    false,
                    None,
                    Some(format!("no belief about {name} before the step")),
                ),
            }
        }
    }
}
