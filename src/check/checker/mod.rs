//! The checker proper: one pass over the declarations, one over the steps
//! (names, options, belief typestate, geometry), one over the expectations.
//! Every error is collected; a step with an error still updates the belief
//! flow as it meant to, so that one mistake does not cascade into others.

mod declarations;
mod expectations;
mod flow;
mod meshes;
mod steps;

use flow::{Belief, Flow};

use super::Checked;
use super::codes;
use super::task::*;
use crate::diagnostic::Diagnostic;
use crate::syntax::Span;
use crate::syntax::ast::{self, StatementKind};
use std::collections::HashMap;

/// A step as the expectations see it, whether or not it checked cleanly.
struct Slot {
    label: Option<String>,
    verb: &'static str,
    span: Span,
    before: Vec<Belief>,
    after: Vec<Belief>,
}

struct Checker<'a> {
    source: &'a str,
    lines: crate::span::Lines,
    facts: &'a CellFacts,
    files: &'a super::Files,
    diagnostics: Vec<Diagnostic>,
    parts: Vec<Part>,
    part_names: HashMap<String, PartId>,
    labels: HashMap<String, Span>,
    /// The belief typestate.
    flow: Flow,
    steps: Vec<Step>,
    slots: Vec<Slot>,
    /// A step before this point did not parse: its effect on the beliefs is
    /// unknown, so belief-flow errors after it would be guesses and are not
    /// reported.
    flow_unknown: bool,
    broken: &'a [ast::BrokenStatement],
}

pub(super) fn check(
    file: &ast::TaskFile,
    source: &str,
    facts: &CellFacts,
    files: &super::Files,
) -> Checked {
    let mut checker = Checker {
        source,
        lines: crate::span::Lines::new(source),
        facts,
        files,
        diagnostics: Vec::new(),
        parts: Vec::new(),
        part_names: HashMap::new(),
        labels: HashMap::new(),
        flow: Flow::default(),
        steps: Vec::new(),
        slots: Vec::new(),
        flow_unknown: false,
        broken: &file.broken,
    };
    let (name, cell) = checker.header(file);
    for statement in &file.statements {
        if let StatementKind::Part(part) = &statement.kind {
            checker.part(part, statement.span);
        }
    }
    checker.flow = Flow::new(checker.parts.len());
    for statement in &file.statements {
        checker.flow_unknown |= file.broken.iter().any(|b| {
            b.span.start < statement.span.start
                && b.verb.as_deref().is_some_and(|v| STEP_WORDS.contains(&v))
        });
        checker.label(statement);
        checker.step(statement);
    }
    let mut expectations = Vec::new();
    for statement in &file.statements {
        if let StatementKind::Expect(expect) = &statement.kind
            && let Some(expectation) = checker.expectation(expect, statement.span)
        {
            expectations.push(expectation);
        }
    }
    let mut diagnostics = checker.diagnostics;
    diagnostics.sort_by_key(|d| d.primary_span().map_or(0, |s| s.start));
    let task = if diagnostics.iter().any(Diagnostic::is_error) {
        None
    } else {
        Some(Task {
            name,
            cell,
            parts: checker.parts,
            steps: checker.steps,
            expectations,
        })
    };
    Checked { task, diagnostics }
}

/// The statement words that start steps.
const STEP_WORDS: &[&str] = &["calibrate", "locate", "grasp", "touch", "insert", "release"];

/// Codes whose errors depend on the belief flow of earlier steps.
const FLOW_CODES: &[&str] = &[
    codes::not_located,
    codes::gripper_busy,
    codes::already_held,
    codes::not_held,
    codes::touch_held,
    codes::locate_held,
    codes::no_belief_after_step,
    codes::no_belief_before_step,
];

impl Checker<'_> {
    pub(super) fn push(&mut self, diagnostic: Diagnostic) {
        if self.flow_unknown && FLOW_CODES.contains(&diagnostic.code) {
            return;
        }
        self.diagnostics.push(diagnostic);
    }
}

fn rotate_bound_single(at: Span) -> Diagnostic {
    Diagnostic::error(
        codes::rotate_bound_single_pin,
        "`rotate-bound` with a single pin",
    )
    .with_label(at, "nothing to rotate to")
    .with_help("`rotate-bound` searches the rotation about the first pin for the second: use it with `insert pins=2 …`")
}

fn step_verb(kind: &StatementKind) -> &'static str {
    match kind {
        StatementKind::Calibrate { .. } => "calibrate",
        StatementKind::Locate { .. } => "locate",
        StatementKind::Grasp { .. } => "grasp",
        StatementKind::Touch { .. } => "touch",
        StatementKind::InsertPin { .. } | StatementKind::InsertPins { .. } => "insert",
        StatementKind::Release { .. } => "release",
        StatementKind::Place { .. } => "place",
        _ => "",
    }
}

/// Finds `count` pairs (held feature, target feature) of a hole and a
/// narrower pin whose spacings in the parts' xy planes agree within the
/// smallest clearance of the pairs. Pairs are tried in declaration order, so
/// `h1 → p1, h2 → p2` wins over a crossed assignment when both fit.
fn match_features(moving: &Part, target: &Part, count: usize) -> Option<Vec<FeaturePair>> {
    let fits = |m: &Feature, t: &Feature| -> Option<f64> {
        let (hole, pin) = match (m.kind, t.kind) {
            (FeatureKind::Hole, FeatureKind::Pin) => (m, t),
            (FeatureKind::Pin, FeatureKind::Hole) => (t, m),
            _ => return None,
        };
        (hole.radius > pin.radius).then_some(hole.radius - pin.radius)
    };
    fn search(
        moving: &Part,
        target: &Part,
        count: usize,
        chosen: &mut Vec<(FeaturePair, f64)>,
        fits: &dyn Fn(&Feature, &Feature) -> Option<f64>,
    ) -> bool {
        if chosen.len() == count {
            return true;
        }
        for (mi, m) in moving.features.iter().enumerate() {
            if chosen.iter().any(|(p, _)| p.moving == mi) {
                continue;
            }
            for (ti, t) in target.features.iter().enumerate() {
                if chosen.iter().any(|(p, _)| p.target == ti) {
                    continue;
                }
                let Some(clearance) = fits(m, t) else {
                    continue;
                };
                let spacing_ok = chosen.iter().all(|(p, c)| {
                    let dm = (moving.features[p.moving].position_in_part - m.position_in_part).xy();
                    let dt = (target.features[p.target].position_in_part - t.position_in_part).xy();
                    (dm.norm() - dt.norm()).abs() <= clearance.min(*c)
                });
                if !spacing_ok {
                    continue;
                }
                chosen.push((
                    FeaturePair {
                        moving: mi,
                        target: ti,
                    },
                    clearance,
                ));
                if search(moving, target, count, chosen, fits) {
                    return true;
                }
                chosen.pop();
            }
        }
        false
    }
    let mut chosen = Vec::new();
    search(moving, target, count, &mut chosen, &fits)
        .then(|| chosen.into_iter().map(|(p, _)| p).collect())
}
