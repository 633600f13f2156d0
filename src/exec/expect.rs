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
            relative_to,
            step,
            measure,
            comparison,
            bound,
        } => {
            let name = &task.parts[*part].name;
            let Some(after_step) = ran(*step) else {
                return record(false, None, Some("the step did not run".to_string()));
            };
            // What is measured, after a step: the part's own belief on its
            // axes, or its pose relative to the reference on the
            // reference's axes.
            let (what, sigmas_after, sigmas_before) = match relative_to {
                None => {
                    let of =
                        |s: &StepRecord| s.parts.get(name).map(|r| (r.sigma_part_frame, r.volume));
                    (name.clone(), of(after_step), before(steps, *step, of))
                }
                Some(reference) => {
                    let reference = &task.parts[*reference].name;
                    let of = |s: &StepRecord| {
                        s.relative
                            .iter()
                            .find(|r| &r.part == name && &r.relative_to == reference)
                            .map(|r| (r.sigma, r.volume))
                    };
                    (
                        format!("{name} relative to {reference}"),
                        of(after_step),
                        before(steps, *step, of),
                    )
                }
            };
            let Some((after, after_volume)) = sigmas_after else {
                return record(
                    false,
                    None,
                    Some(format!("no belief about {what} after the step")),
                );
            };
            let measured = match measure {
                Measure::Sigma(axis) => Some(after.get(axis_index(*axis))),
                Measure::Shrink(axis) => sigmas_before.and_then(|(b, _)| {
                    let (sa, sb) = (after.get(axis_index(*axis)), b.get(axis_index(*axis)));
                    (sb > 0.0).then(|| 1.0 - sa / sb)
                }),
                Measure::ShrinkVolume => sigmas_before
                    .filter(|(_, v)| *v > 0.0)
                    .map(|(_, v)| 1.0 - after_volume / v),
            };
            match measured {
                Some(value) => record(comparison.holds(value, *bound), Some(value), None),
                None => record(
                    false,
                    None,
                    Some(format!("no belief about {what} before the step")),
                ),
            }
        }
    }
}

/// The measure after the last step that ran before `step`.
fn before<T>(
    steps: &[StepRecord],
    step: usize,
    of: impl Fn(&StepRecord) -> Option<T>,
) -> Option<T> {
    steps.iter().rfind(|s| s.index < step).and_then(of)
}
