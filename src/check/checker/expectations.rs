//! The expectations: the step and part they name, and whether a belief is
//! there to measure before and after.

use super::*;
use crate::check::codes;
use crate::check::task::*;
use crate::check::units::{self, Dimension};
use crate::diagnostic::Diagnostic;
use crate::syntax::Span;
use crate::syntax::ast::{self};

impl Checker<'_> {
    pub(super) fn resolve_step(&mut self, step: &ast::StepRef) -> Option<usize> {
        match step {
            ast::StepRef::Label(ident) => {
                if let Some(index) = self
                    .slots
                    .iter()
                    .position(|s| s.label.as_deref() == Some(ident.name.as_str()))
                {
                    return Some(index);
                }
                if self
                    .broken
                    .iter()
                    .any(|b| b.label.as_deref() == Some(ident.name.as_str()))
                {
                    // The step exists but did not parse; its error is reported.
                    return None;
                }
                let labels: Vec<&str> = self
                    .slots
                    .iter()
                    .filter_map(|s| s.label.as_deref())
                    .collect();
                let mut d = Diagnostic::error(
                    codes::unknown_step,
                    format!("no step is labelled `{}`", ident.name),
                )
                .with_label(ident.span, "unknown step");
                d = match crate::suggest::closest(&ident.name, &labels) {
                    Some(best) => d.with_help(format!("did you mean `{best}`?")),
                    None => d.with_help(format!(
                        "label a step with `{}: grasp …`, or name it by its verb",
                        ident.name
                    )),
                };
                self.push(d);
                None
            }
            ast::StepRef::Verb(ident) => {
                if self
                    .broken
                    .iter()
                    .any(|b| b.verb.as_deref() == Some(ident.name.as_str()))
                {
                    // A step with this verb did not parse: which step is meant is unknown.
                    return None;
                }
                let matching: Vec<usize> = self
                    .slots
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| s.verb == ident.name)
                    .map(|(i, _)| i)
                    .collect();
                match matching.as_slice() {
                    [one] => Some(*one),
                    [] => {
                        self.push(
                            Diagnostic::error(
                                codes::unknown_step,
                                format!("the task has no `{}` step", ident.name),
                            )
                            .with_label(ident.span, "no such step")
                            .with_help("name a step the task has, by its label or its verb"),
                        );
                        None
                    }
                    many => {
                        let mut d = Diagnostic::error(
                            codes::ambiguous_step,
                            format!(
                                "`{}` is ambiguous: the task has {} `{}` steps",
                                ident.name,
                                many.len(),
                                ident.name
                            ),
                        )
                        .with_label(ident.span, "which one?");
                        for &index in many {
                            let span = self.slots[index].span;
                            d = d.with_label(span, format!("a `{}` step", ident.name));
                        }
                        d = d.with_help(format!(
                            "label the step you mean (`pick: {} …`) and name the label",
                            ident.name
                        ));
                        self.push(d);
                        None
                    }
                }
            }
        }
    }

    pub(super) fn expectation(
        &mut self,
        expect: &ast::ExpectDecl,
        span: Span,
    ) -> Option<Expectation> {
        let text = self.source[span.start..span.end].trim().to_string();
        let line = self.lines.line_of(span);
        let min_pass_rate = match &expect.rate {
            None => None,
            Some(q) => match units::percent(q, "the pass rate") {
                Ok(r) => Some(r),
                Err(d) => {
                    self.push(d);
                    None
                }
            },
        };
        let kind = match &expect.kind {
            ast::ExpectKind::Succeeds { step } => {
                let step = self.resolve_step(step)?;
                self.step_id_of_slot(step)
                    .map(|step| ExpectationKind::Succeeds { step })
            }
            ast::ExpectKind::Belief {
                part,
                relative_to,
                step,
                predicate,
            } => self.belief_expectation(part, relative_to.as_ref(), step, predicate),
        }?;
        if expect.rate.is_some() && min_pass_rate.is_none() {
            return None;
        }
        Some(Expectation {
            text,
            line,
            kind,
            min_pass_rate,
        })
    }

    /// The index in `steps` of a slot's step: slots and steps differ when a
    /// step had errors (then there is no typed task anyway).
    pub(super) fn step_id_of_slot(&self, slot: usize) -> Option<StepId> {
        let span = self.slots[slot].span;
        self.steps.iter().position(|s| s.span == span)
    }

    pub(super) fn belief_expectation(
        &mut self,
        part: &ast::Ident,
        relative_to: Option<&ast::Ident>,
        step: &ast::StepRef,
        predicate: &ast::Predicate,
    ) -> Option<ExpectationKind> {
        let part_id = self.resolve_part(part);
        let reference = relative_to.map(|other| (other, self.resolve_part(other)));
        let slot = self.resolve_step(step);
        let measure = self.measure(predicate);
        // A shrink's bound is a percentage whatever the axis: check it even
        // when the axis is wrong, so both mistakes are reported at once.
        let bound = match measure {
            Some(m) => self.bound(m, predicate),
            None if predicate.function.name == "shrink" => {
                self.bound(Measure::ShrinkVolume, predicate)
            }
            None => None,
        };
        let reference = match reference {
            None => None,
            Some((other, Some(other_id))) if Some(other_id) == part_id => {
                self.push(
                    Diagnostic::error(
                        codes::relative_to_itself,
                        format!("`{}` relative to itself", part.name),
                    )
                    .with_label(other.span, "the same part")
                    .with_help(format!(
                        "name the part `{}` is assembled with, or drop `relative to`",
                        part.name
                    )),
                );
                return None;
            }
            Some((other, Some(other_id))) => Some((other, other_id)),
            Some((_, None)) => return None,
        };
        let (part_id, slot, measure, bound) = (part_id?, slot?, measure?, bound?);
        let mut known = true;
        for (ident, id) in std::iter::once((part, part_id)).chain(reference) {
            known &= self.has_beliefs(ident, id, slot, step, measure, predicate);
        }
        if !known {
            return None;
        }
        let comparison = match predicate.comparison {
            ast::Comparison::AtMost => Comparison::AtMost,
            ast::Comparison::Below => Comparison::Below,
            ast::Comparison::AtLeast => Comparison::AtLeast,
            ast::Comparison::Above => Comparison::Above,
        };
        let step = self.step_id_of_slot(slot)?;
        Some(ExpectationKind::Belief {
            part: part_id,
            relative_to: reference.map(|(_, id)| id),
            step,
            measure,
            comparison,
            bound,
        })
    }

    /// Whether `part` has a belief after the step (and before it, for a
    /// shrink); a diagnostic when not.
    fn has_beliefs(
        &mut self,
        part: &ast::Ident,
        part_id: PartId,
        slot: usize,
        step: &ast::StepRef,
        measure: Measure,
        predicate: &ast::Predicate,
    ) -> bool {
        let step_name = step.ident().name.clone();
        let step_span = self.slots[slot].span;
        if self.slots[slot].after[part_id] == Belief::None {
            self.push(
                Diagnostic::error(
                    codes::no_belief_after_step,
                    format!(
                        "`{}` has no belief after `{step_name}`: it is not located by then",
                        part.name
                    ),
                )
                .with_label(part.span, "no belief to test")
                .with_label(step_span, "the step")
                .with_help(format!(
                    "name a step after `locate {} …`, or locate it earlier",
                    part.name
                )),
            );
            return false;
        }
        if !matches!(measure, Measure::Sigma(_)) && self.slots[slot].before[part_id] == Belief::None
        {
            self.push(
                Diagnostic::error(
                    codes::no_belief_before_step,
                    format!(
                        "`shrink` over `{step_name}` needs a belief about `{}` before it",
                        part.name
                    ),
                )
                .with_label(predicate.span, "nothing to compare with")
                .with_label(step_span, "the part is first located by this step")
                .with_help(
                    "a shrink compares σ after a step with σ before it; use `sigma(…) <= …` here",
                ),
            );
            return false;
        }
        true
    }

    pub(super) fn measure(&mut self, predicate: &ast::Predicate) -> Option<Measure> {
        let function = predicate.function.name.as_str();
        if function != "sigma" && function != "shrink" {
            let mut d = Diagnostic::error(
                codes::unknown_function,
                format!("unknown predicate `{function}`"),
            )
            .with_label(predicate.function.span, "not a predicate");
            d = match crate::suggest::closest(function, &["sigma", "shrink"]) {
                Some(best) => d.with_help(format!("did you mean `{best}`?")),
                None => d.with_help("a predicate is `sigma(AXIS) <= Q` or `shrink(AXIS) >= P%`"),
            };
            self.push(d);
            return None;
        }
        let axis_name = predicate.axis.name.as_str();
        if axis_name == "volume" {
            if function == "shrink" {
                return Some(Measure::ShrinkVolume);
            }
            self.push(
                Diagnostic::error(
                    codes::volume_needs_shrink,
                    "`sigma(volume)` is not a measure",
                )
                .with_label(predicate.axis.span, "volume is measured as a shrink")
                .with_help("write `shrink(volume) >= 50%`, or name an axis: x y z rx ry rz"),
            );
            return None;
        }
        let Some(axis) = Axis::ALL.into_iter().find(|a| a.name() == axis_name) else {
            let mut names: Vec<&str> = Axis::ALL.iter().map(|a| a.name()).collect();
            if function == "shrink" {
                names.push("volume");
            }
            let mut d =
                Diagnostic::error(codes::unknown_axis, format!("unknown axis `{axis_name}`"))
                    .with_label(predicate.axis.span, "not an axis");
            d = match crate::suggest::closest(axis_name, &names) {
                Some(best) => d.with_help(format!("did you mean `{best}`?")),
                None => d.with_help(format!(
                    "axes are in the part's own frame: {}",
                    names.join(" ")
                )),
            };
            self.push(d);
            return None;
        };
        Some(if function == "sigma" {
            Measure::Sigma(axis)
        } else {
            Measure::Shrink(axis)
        })
    }

    pub(super) fn bound(&mut self, measure: Measure, predicate: &ast::Predicate) -> Option<f64> {
        let result = match measure {
            Measure::Sigma(axis) => {
                let dimension = if axis.is_rotation() {
                    Dimension::Angle
                } else {
                    Dimension::Length
                };
                units::to_si(
                    &predicate.bound,
                    dimension,
                    &format!("`sigma({})`", axis.name()),
                )
            }
            Measure::Shrink(_) | Measure::ShrinkVolume => {
                units::percent(&predicate.bound, "a shrink")
            }
        };
        match result {
            Ok(v) => Some(v),
            Err(d) => {
                self.push(d);
                None
            }
        }
    }
}
