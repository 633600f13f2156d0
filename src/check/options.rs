//! `key=value` options: which keys a statement takes, their kinds, and the
//! diagnostics for unknown, duplicate and ill-typed options.

use super::codes;
use super::units::{self, Dimension};
use crate::diagnostic::Diagnostic;
use crate::syntax::Span;
use crate::syntax::ast::{OptionArg, Value};
use std::collections::HashMap;

/// What an option's value must be.
#[derive(Debug, Clone, Copy)]
pub(super) enum Kind {
    /// A whole number in `min..=max`.
    Count { min: u64, max: u64 },
    /// A positive quantity of this dimension.
    Positive(Dimension),
    /// A positive multiple of σ, at most `max`.
    Sigma { max: f64 },
    /// One of these words.
    Word(&'static [&'static str]),
}

/// An option a statement takes.
#[derive(Debug, Clone, Copy)]
pub(super) struct Spec {
    pub key: &'static str,
    pub kind: Kind,
}

/// A validated option value.
#[derive(Debug, Clone)]
pub(super) enum Got {
    Count(usize),
    Number(f64),
    Word(String),
}

/// The options of one statement that passed validation.
#[derive(Debug, Default)]
pub(super) struct Options {
    values: HashMap<&'static str, (Got, Span)>,
}

impl Options {
    pub fn count(&self, key: &str, default: usize) -> usize {
        match self.values.get(key) {
            Some((Got::Count(n), _)) => *n,
            _ => default,
        }
    }

    pub fn number(&self, key: &str) -> Option<f64> {
        match self.values.get(key) {
            Some((Got::Number(x), _)) => Some(*x),
            _ => None,
        }
    }

    pub fn word(&self, key: &str) -> Option<&str> {
        match self.values.get(key) {
            Some((Got::Word(w), _)) => Some(w),
            _ => None,
        }
    }

    pub fn span(&self, key: &str) -> Option<Span> {
        self.values.get(key).map(|(_, span)| *span)
    }
}

/// Validates `options` against `specs`; every problem becomes a diagnostic.
/// `owner` names the statement in messages ("`grasp`").
pub(super) fn read(
    options: &[OptionArg],
    specs: &[Spec],
    owner: &str,
    diagnostics: &mut Vec<Diagnostic>,
) -> Options {
    let mut seen: HashMap<&str, Span> = HashMap::new();
    let mut out = Options::default();
    for option in options {
        let key = option.key.name.as_str();
        let Some(spec) = specs.iter().find(|s| s.key == key) else {
            let known: Vec<&str> = specs.iter().map(|s| s.key).collect();
            let mut d = Diagnostic::error(
                codes::unknown_option,
                format!("{owner} has no option `{key}`"),
            )
            .with_label(option.key.span, "unknown option");
            d = match crate::suggest::closest(key, &known) {
                Some(best) => d.with_help(format!("did you mean `{best}`?")),
                None if known.is_empty() => d.with_help(format!("{owner} takes no options")),
                None => d.with_help(format!("{owner} takes: {}", known.join(", "))),
            };
            diagnostics.push(d);
            continue;
        };
        if let Some(first) = seen.get(key) {
            diagnostics.push(
                Diagnostic::error(
                    codes::duplicate_option,
                    format!("option `{key}` given twice"),
                )
                .with_label(option.span, "given again here")
                .with_label(*first, "first given here")
                .with_help("keep one of them"),
            );
            continue;
        }
        seen.insert(spec.key, option.span);
        let what = format!("`{key}`");
        let got = match (&option.value, spec.kind) {
            (Value::Quantity(q), Kind::Count { min, max }) => {
                units::count(q, min, max, key).map(Got::Count)
            }
            (Value::Quantity(q), Kind::Positive(dimension)) => {
                units::positive_si(q, dimension, &what).map(Got::Number)
            }
            (Value::Quantity(q), Kind::Sigma { max }) => {
                units::positive_si(q, Dimension::Sigma, &what).and_then(|k| {
                    if k <= max {
                        Ok(Got::Number(k))
                    } else {
                        Err(Diagnostic::error(
                            codes::number_out_of_range,
                            format!("{what} is at most {max}σ"),
                        )
                        .with_label(q.span, "too many σ")
                        .with_help("3σ already covers 98.9 % of a planar Gaussian"))
                    }
                })
            }
            (Value::Word(w), Kind::Word(words)) => {
                if words.contains(&w.name.as_str()) {
                    Ok(Got::Word(w.name.clone()))
                } else {
                    let mut d = Diagnostic::error(
                        codes::unknown_value,
                        format!("{what} cannot be `{}`", w.name),
                    )
                    .with_label(w.span, "unknown value");
                    d = match crate::suggest::closest(&w.name, words) {
                        Some(best) => d.with_help(format!("did you mean `{best}`?")),
                        None => d.with_help(format!("{what} is one of: {}", words.join(", "))),
                    };
                    Err(d)
                }
            }
            (value, kind) => Err(Diagnostic::error(
                codes::wrong_unit,
                format!("{what} takes {}", kind_phrase(kind)),
            )
            .with_label(value.span(), "not that kind of value")
            .with_help(format!("for example `{key}={}`", kind_example(kind)))),
        };
        match got {
            Ok(got) => {
                out.values.insert(spec.key, (got, option.value.span()));
            }
            Err(d) => diagnostics.push(d),
        }
    }
    out
}

fn kind_phrase(kind: Kind) -> String {
    match kind {
        Kind::Count { .. } => "a whole number".to_string(),
        Kind::Positive(dimension) => dimension.phrase().to_string(),
        Kind::Sigma { .. } => "a multiple of σ".to_string(),
        Kind::Word(words) => format!("one of: {}", words.join(", ")),
    }
}

fn kind_example(kind: Kind) -> String {
    match kind {
        Kind::Count { min, .. } => min.to_string(),
        Kind::Positive(dimension) => dimension.example().to_string(),
        Kind::Sigma { .. } => "3σ".to_string(),
        Kind::Word(words) => words.first().copied().unwrap_or("").to_string(),
    }
}
