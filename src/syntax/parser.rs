//! The parser: the only file that sees pest types.
//!
//! It splits the source at statement boundaries (line ends outside a part's
//! braces), parses each statement with the grammar's `statement_chunk` rule
//! and turns the pest pairs at once into the AST of [`super::ast`]. A syntax
//! error in one statement does not hide the errors of the others: the result
//! holds every statement that parsed and one diagnostic per statement that
//! did not.

use super::ast::*;
use super::{Parsed, Span};
use crate::diagnostic::Diagnostic;
use pest::Parser as _;
use pest::error::{ErrorVariant, InputLocation};
use pest::iterators::Pair;

#[derive(pest_derive::Parser)]
#[grammar = "grammar/task.pest"]
struct TaskGrammar;

/// Words that start a statement; also the words that end an unclosed part block.
pub(crate) const STATEMENT_WORDS: &[&str] = &[
    "task",
    "cell",
    "part",
    "calibrate",
    "locate",
    "grasp",
    "touch",
    "insert",
    "release",
    "place",
    "expect",
];

/// The reserved words of the language (they cannot be names).
pub const KEYWORDS: &[&str] = &[
    "task",
    "cell",
    "part",
    "fixed",
    "pin",
    "hole",
    "at",
    "calibrate",
    "handeye",
    "locate",
    "via",
    "grasp",
    "planar",
    "touch",
    "localize",
    "insert",
    "onto",
    "release",
    "place",
    "expect",
    "after",
    "succeeds",
    "in",
    "of",
    "runs",
];

pub(super) fn parse(source: &str) -> Parsed {
    let mut statements = Vec::new();
    let mut broken = Vec::new();
    let mut diagnostics = Vec::new();
    for Chunk {
        span: chunk,
        unclosed_brace,
    } in statement_chunks_with_blocks(source)
    {
        let text = &source[chunk.start..chunk.end];
        if let Some(brace) = unclosed_brace {
            diagnostics.push(
                Diagnostic::error("sigmatask::syntax::unclosed_block", "unclosed `{`")
                    .with_label(Span::new(brace, brace + 1), "this `{` is never closed")
                    .with_label(
                        Span::new(chunk.end, chunk.end),
                        "the block should close here",
                    )
                    .with_help("end the part's features with `}` on a line of its own"),
            );
            broken.push(broken_statement(text, chunk));
            continue;
        }
        if let Some(diagnostic) = unknown_statement(text, chunk.start) {
            diagnostics.push(diagnostic);
            broken.push(broken_statement(text, chunk));
            continue;
        }
        match TaskGrammar::parse(Rule::statement_chunk, text) {
            Ok(mut pairs) => {
                let Some(chunk_pair) = pairs.next() else {
                    continue;
                };
                let convert = Converter {
                    offset: chunk.start,
                };
                for pair in chunk_pair.into_inner() {
                    if pair.as_rule() == Rule::statement {
                        statements.push(convert.statement(pair));
                    }
                }
            }
            Err(error) => {
                diagnostics.push(syntax_error(&error, text, chunk.start));
                broken.push(broken_statement(text, chunk));
            }
        }
    }
    Parsed {
        file: TaskFile { statements, broken },
        diagnostics,
    }
}

/// What can be read of a statement that does not parse: its label and verb.
fn broken_statement(text: &str, span: Span) -> BrokenStatement {
    let trimmed = text.trim_start();
    let word = first_word(trimmed);
    let after = trimmed[word.len()..].trim_start();
    let (label, rest) = match after.strip_prefix(':') {
        Some(rest) if !word.is_empty() && !KEYWORDS.contains(&word) => {
            (Some(word.to_string()), rest.trim_start())
        }
        _ => (None, trimmed),
    };
    let verb = first_word(rest);
    let after_verb = rest[verb.len()..].trim_start();
    let name = first_word(after_verb);
    BrokenStatement {
        part_name: (verb == "part" && !name.is_empty()).then(|| name.to_string()),
        label,
        verb: STATEMENT_WORDS.contains(&verb).then(|| verb.to_string()),
        span,
    }
}

/// Whether the whole-file rule of the grammar accepts `source`. Used by tests
/// to keep the grammar's `task_file` rule in agreement with the
/// statement-by-statement parse.
pub fn grammar_accepts_file(source: &str) -> bool {
    TaskGrammar::parse(Rule::task_file, source).is_ok()
}

// ---------------------------------------------------------------- chunking

/// Splits the source into statements: a statement ends at the end of its
/// line unless a `{` is open; an unclosed block ends where a line starts with
/// a statement word (the parser then reports the missing `}`).
#[cfg(test)]
fn statement_chunks(source: &str) -> Vec<Span> {
    statement_chunks_with_blocks(source)
        .into_iter()
        .map(|c| c.span)
        .collect()
}

/// A statement's text, and the `{` it leaves open, if any.
struct Chunk {
    span: Span,
    unclosed_brace: Option<usize>,
}

fn statement_chunks_with_blocks(source: &str) -> Vec<Chunk> {
    let mut chunks = Vec::new();
    let mut current: Option<(usize, usize)> = None; // (start, end so far)
    let mut depth: i64 = 0;
    let mut open_brace: Option<usize> = None;
    let mut line_start = 0;
    while line_start < source.len() {
        let line_end = source[line_start..]
            .find('\n')
            .map_or(source.len(), |i| line_start + i);
        let line = &source[line_start..line_end];
        let content = strip_comment(line);
        let first_offset = content.len() - content.trim_start().len();
        let blank = content.trim().is_empty();
        if let Some((start, _)) = current
            && depth > 0
            && !blank
            && starts_statement(content.trim_start())
        {
            chunks.push(Chunk {
                span: Span::new(start, trimmed_end(source, start, line_start)),
                unclosed_brace: open_brace.take(),
            });
            current = None;
            depth = 0;
        }
        if !blank {
            let (opens, closes) = count_braces(content);
            match current {
                None => current = Some((line_start + first_offset, line_end)),
                Some((start, _)) => current = Some((start, line_end)),
            }
            if depth == 0 && opens > 0 {
                open_brace = content.find('{').map(|i| line_start + i);
            }
            depth += opens - closes;
            if depth <= 0 {
                if let Some((start, end)) = current.take() {
                    chunks.push(Chunk {
                        span: Span::new(start, end),
                        unclosed_brace: None,
                    });
                }
                open_brace = None;
                depth = 0;
            }
        } else if let Some((start, _)) = current {
            current = Some((start, line_end));
        }
        line_start = line_end + 1;
    }
    if let Some((start, end)) = current {
        chunks.push(Chunk {
            span: Span::new(start, trimmed_end(source, start, end)),
            unclosed_brace: open_brace,
        });
    }
    chunks
}

fn trimmed_end(source: &str, start: usize, end: usize) -> usize {
    start + source[start..end].trim_end().len()
}

/// The line without its comment (a `#` inside a string is not a comment).
fn strip_comment(line: &str) -> &str {
    let mut in_string = false;
    for (i, c) in line.char_indices() {
        match c {
            '"' => in_string = !in_string,
            '#' if !in_string => return &line[..i],
            _ => {}
        }
    }
    line
}

fn count_braces(content: &str) -> (i64, i64) {
    let mut in_string = false;
    let (mut opens, mut closes) = (0, 0);
    for c in content.chars() {
        match c {
            '"' => in_string = !in_string,
            '{' if !in_string => opens += 1,
            '}' if !in_string => closes += 1,
            _ => {}
        }
    }
    (opens, closes)
}

fn first_word(text: &str) -> &str {
    let end = text
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(text.len());
    &text[..end]
}

fn starts_statement(line: &str) -> bool {
    let word = first_word(line);
    STATEMENT_WORDS.contains(&word) || line[word.len()..].trim_start().starts_with(':')
}

/// A statement that does not start with a statement word (after an optional
/// label) gets its own diagnostic: pest would only say what it expected at
/// the furthest point it reached, which reads badly here.
fn unknown_statement(text: &str, offset: usize) -> Option<Diagnostic> {
    let mut rest = text.trim_start();
    let mut at = offset + (text.len() - rest.len());
    let word = first_word(rest);
    if !word.is_empty() && !STATEMENT_WORDS.contains(&word) {
        let after = rest[word.len()..].trim_start();
        if let Some(stripped) = after.strip_prefix(':') {
            // A label: the statement proper follows it.
            let skipped = rest.len() - stripped.len();
            rest = stripped.trim_start();
            at += skipped + (stripped.len() - rest.len());
        }
    }
    let word = first_word(rest);
    if STATEMENT_WORDS.contains(&word) {
        return None;
    }
    if word.is_empty() {
        // Not a word at all: let the grammar describe what it expected.
        return None;
    }
    let span = Span::new(at, at + word.len());
    let mut diagnostic = Diagnostic::error(
        "sigmatask::syntax::unknown_statement",
        format!("unknown statement `{word}`"),
    )
    .with_label(span, "not a statement word");
    diagnostic = match crate::suggest::closest(word, STATEMENT_WORDS) {
        Some(best) => diagnostic.with_help(format!("did you mean `{best}`?")),
        None => diagnostic.with_help(format!(
            "a statement starts with one of: {}",
            STATEMENT_WORDS.join(", ")
        )),
    };
    Some(diagnostic)
}

// ---------------------------------------------------------------- errors

fn describe(rule: Rule) -> Option<&'static str> {
    Some(match rule {
        Rule::ident => "a name",
        Rule::number => "a number",
        Rule::unit => "a unit",
        Rule::sigma_mark => "`σ`",
        Rule::quantity => "a quantity",
        Rule::vector => "a vector `(x, y, z) unit`",
        Rule::word => "a word",
        Rule::string | Rule::string_text => "a quoted string",
        Rule::option_key | Rule::option => "an option `key=value`",
        Rule::value => "a value",
        Rule::shape => "a shape like `box(20 mm, 50 mm, 110 mm)`",
        Rule::part_body => "`{`",
        Rule::feature | Rule::feature_kind | Rule::kw_pin | Rule::kw_hole => "`pin` or `hole`",
        Rule::feature_ref => "a feature `part.feature`",
        Rule::kw_task => "`task`",
        Rule::kw_cell => "`cell`",
        Rule::kw_part => "`part`",
        Rule::kw_fixed => "`fixed`",
        Rule::kw_at => "`at`",
        Rule::kw_calibrate => "`calibrate`",
        Rule::kw_handeye => "`handeye`",
        Rule::kw_locate => "`locate`",
        Rule::kw_via => "`via`",
        Rule::kw_grasp => "`grasp`",
        Rule::kw_planar => "`planar`",
        Rule::kw_touch => "`touch`",
        Rule::kw_localize => "`localize`",
        Rule::kw_insert => "`insert`",
        Rule::kw_pins => "`pins`",
        Rule::kw_onto => "`onto`",
        Rule::kw_release => "`release`",
        Rule::kw_place => "`place`",
        Rule::kw_on | Rule::on_table => "`on table`",
        Rule::kw_table => "`table`",
        Rule::kw_relative | Rule::relative_to => "`relative to PART`",
        Rule::kw_to => "`to`",
        Rule::kw_expect => "`expect`",
        Rule::kw_after => "`after`",
        Rule::kw_succeeds => "`succeeds`",
        Rule::kw_in => "`in`",
        Rule::kw_of => "`of`",
        Rule::kw_runs => "`runs`",
        Rule::verb | Rule::step_ref => "a step (a label or a verb)",
        Rule::comparison => "a comparison (`<=`, `<`, `>=`, `>`)",
        Rule::predicate => "a predicate like `sigma(x) <= 1 mm`",
        Rule::expect_belief | Rule::expect_succeeds => "an expectation",
        Rule::rate => "`in P% of runs`",
        Rule::label => "a label",
        Rule::statement | Rule::statement_chunk | Rule::task_file => "a statement",
        Rule::EOI => "end of line",
        _ => return None,
    })
}

fn syntax_error(error: &pest::error::Error<Rule>, text: &str, offset: usize) -> Diagnostic {
    let position = match error.location {
        InputLocation::Pos(p) => p,
        InputLocation::Span((start, _)) => start,
    };
    let position = position.min(text.len());
    let rest = &text[position..];
    let found_word = first_word(rest);
    let (found, len) = if rest.is_empty() || rest.starts_with('\n') || rest.starts_with('#') {
        ("end of line".to_string(), 0)
    } else if !found_word.is_empty() {
        (format!("`{found_word}`"), found_word.len())
    } else {
        let c = rest.chars().next().unwrap_or(' ');
        (format!("`{c}`"), c.len_utf8())
    };
    let mut expected: Vec<&'static str> = Vec::new();
    let mut wanted_name = false;
    let mut message_text = String::new();
    match &error.variant {
        ErrorVariant::ParsingError { positives, .. } => {
            for rule in positives {
                wanted_name |= *rule == Rule::ident;
                if let Some(text) = describe(*rule)
                    && !expected.contains(&text)
                {
                    expected.push(text);
                }
            }
        }
        ErrorVariant::CustomError { message } => message_text = message.clone(),
    }
    let message = if !message_text.is_empty() {
        message_text
    } else if expected.is_empty() {
        format!("unexpected {found}")
    } else {
        format!("expected {}, found {found}", join_or(&expected))
    };
    let span = Span::new(position + offset, position + offset + len);
    let label = if expected.is_empty() {
        "unexpected here".to_string()
    } else {
        format!("expected {}", join_or(&expected))
    };
    let mut diagnostic =
        Diagnostic::error("sigmatask::syntax::unexpected", message).with_label(span, label);
    let help = if wanted_name && KEYWORDS.contains(&found_word) {
        format!("`{found_word}` is a keyword and cannot be used as a name")
    } else if expected.contains(&"an option `key=value`") {
        "options are written `key=value`, with the unit after the number: `force=10 N`".to_string()
    } else if expected.contains(&"a unit") {
        format!("units: {}", "um mm cm m, deg rad, N, ms s, mm/s m/s, %")
    } else {
        let verb = broken_statement(text, Span::new(0, 0)).verb;
        match verb.as_deref().and_then(statement_form) {
            Some(form) => format!("the form is `{form}`"),
            None => "see LANGUAGE.md for the statement forms".to_string(),
        }
    };
    diagnostic = diagnostic.with_help(help);
    diagnostic
}

/// The form of each statement, for help lines.
fn statement_form(verb: &str) -> Option<&'static str> {
    Some(match verb {
        "task" => "task NAME",
        "cell" => "cell \"PATH\"",
        "part" => "part NAME = box(X, Y, Z) [fixed] { FEATURES }",
        "calibrate" => "calibrate CAMERA handeye [pairs=N]",
        "locate" => "locate PART via CAMERA [samples=N]",
        "grasp" => "grasp PART planar [particles=N] [force=F] [sigma-width=L]",
        "touch" => "touch localize PART [touches=N] [particles=N]",
        "insert" => {
            "insert pin PART.FEATURE onto PART.FEATURE [OPTIONS]` or `insert pins=N PART onto PART [OPTIONS]"
        }
        "release" => "release PART",
        "place" => "place PART on table [press=F]` or `place PART onto PART [press=F]",
        "expect" => {
            "expect PART [relative to PART] after STEP: PREDICATE` or `expect STEP succeeds"
        }
        _ => return None,
    })
}

fn join_or(items: &[&str]) -> String {
    match items {
        [] => String::new(),
        [one] => one.to_string(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

// ---------------------------------------------------------------- conversion

struct Converter {
    offset: usize,
}

impl Converter {
    fn span(&self, pair: &Pair<'_, Rule>) -> Span {
        let s = pair.as_span();
        Span::new(s.start() + self.offset, s.end() + self.offset)
    }

    fn ident(&self, pair: Pair<'_, Rule>) -> Ident {
        Ident {
            name: pair.as_str().to_string(),
            span: self.span(&pair),
        }
    }

    fn statement(&self, pair: Pair<'_, Rule>) -> Statement {
        let span = self.span(&pair);
        let mut label = None;
        let mut kind = None;
        for inner in pair.into_inner() {
            match inner.as_rule() {
                Rule::label => {
                    label = inner.into_inner().next().map(|p| self.ident(p));
                }
                _ => kind = Some(self.statement_kind(inner)),
            }
        }
        Statement {
            label,
            // The grammar guarantees a statement body; an empty task name is
            // the harmless fallback should it ever not.
            kind: kind.unwrap_or(StatementKind::Task {
                name: Ident {
                    name: String::new(),
                    span,
                },
            }),
            span,
        }
    }

    fn statement_kind(&self, pair: Pair<'_, Rule>) -> StatementKind {
        let rule = pair.as_rule();
        let span = self.span(&pair);
        let mut idents = Vec::new();
        let mut options = Vec::new();
        let mut refs = Vec::new();
        let mut quantities = Vec::new();
        let mut strings = Vec::new();
        let mut other = Vec::new();
        for inner in pair.into_inner() {
            match inner.as_rule() {
                Rule::ident => idents.push(self.ident(inner)),
                Rule::option => options.push(self.option(inner)),
                Rule::feature_ref => refs.push(self.feature_ref(inner)),
                Rule::quantity => quantities.push(self.quantity(inner)),
                Rule::string => strings.push(self.string(inner)),
                _ => other.push(inner),
            }
        }
        let fallback = Ident {
            name: String::new(),
            span,
        };
        let mut idents = idents.into_iter();
        let mut next_ident = || idents.next().unwrap_or_else(|| fallback.clone());
        match rule {
            Rule::task_decl => StatementKind::Task { name: next_ident() },
            Rule::cell_decl => {
                let (path, path_span) = strings.pop().unwrap_or((String::new(), span));
                StatementKind::Cell { path, path_span }
            }
            Rule::part_decl => {
                let name = next_ident();
                let mut part = PartDecl {
                    name,
                    shape: fallback.clone(),
                    shape_args: Vec::new(),
                    shape_options: Vec::new(),
                    shape_span: span,
                    fixed: None,
                    features: Vec::new(),
                };
                for inner in other {
                    match inner.as_rule() {
                        Rule::shape => {
                            part.shape_span = self.span(&inner);
                            for piece in inner.into_inner() {
                                match piece.as_rule() {
                                    Rule::ident => part.shape = self.ident(piece),
                                    Rule::quantity => {
                                        part.shape_args.push(Value::Quantity(self.quantity(piece)))
                                    }
                                    Rule::string => {
                                        let (text, span) = self.string(piece);
                                        part.shape_args.push(Value::Text { text, span });
                                    }
                                    Rule::option => part.shape_options.push(self.option(piece)),
                                    _ => {}
                                }
                            }
                        }
                        Rule::kw_fixed => part.fixed = Some(self.span(&inner)),
                        Rule::part_body => {
                            for feature in inner.into_inner() {
                                if feature.as_rule() == Rule::feature {
                                    part.features.push(self.feature(feature));
                                }
                            }
                        }
                        _ => {}
                    }
                }
                StatementKind::Part(part)
            }
            Rule::calibrate => StatementKind::Calibrate {
                camera: next_ident(),
                options,
            },
            Rule::locate => StatementKind::Locate {
                part: next_ident(),
                camera: next_ident(),
                options,
            },
            Rule::grasp => StatementKind::Grasp {
                part: next_ident(),
                options,
            },
            Rule::touch => StatementKind::Touch {
                part: next_ident(),
                options,
            },
            Rule::insert_pin => {
                let mut refs = refs.into_iter();
                let empty = FeatureRef {
                    part: fallback.clone(),
                    feature: fallback.clone(),
                    span,
                };
                StatementKind::InsertPin {
                    moving: refs.next().unwrap_or_else(|| empty.clone()),
                    target: refs.next().unwrap_or(empty),
                    options,
                }
            }
            Rule::insert_pins => StatementKind::InsertPins {
                count: quantities.pop().unwrap_or(Quantity {
                    value: f64::NAN,
                    text: String::new(),
                    suffix: Suffix::None,
                    span,
                }),
                moving: next_ident(),
                target: next_ident(),
                options,
            },
            Rule::release => StatementKind::Release { part: next_ident() },
            Rule::place => {
                let part = next_ident();
                let surface = match other.iter().find(|p| p.as_rule() == Rule::on_table) {
                    Some(on) => Surface::Table {
                        span: self.span(on),
                    },
                    None => Surface::Onto(next_ident()),
                };
                StatementKind::Place {
                    part,
                    surface,
                    options,
                }
            }
            Rule::expect => StatementKind::Expect(self.expect(other, span)),
            _ => StatementKind::Task { name: fallback },
        }
    }

    fn feature(&self, pair: Pair<'_, Rule>) -> FeatureDecl {
        let span = self.span(&pair);
        let mut kind = FeatureKind::Pin;
        let mut name = None;
        let mut at = None;
        let mut options = Vec::new();
        for inner in pair.into_inner() {
            match inner.as_rule() {
                Rule::feature_kind if inner.as_str().starts_with("hole") => {
                    kind = FeatureKind::Hole;
                }
                Rule::ident => name = Some(self.ident(inner)),
                Rule::vector => at = Some(self.vector(inner)),
                Rule::option => options.push(self.option(inner)),
                _ => {}
            }
        }
        FeatureDecl {
            kind,
            name: name.unwrap_or(Ident {
                name: String::new(),
                span,
            }),
            at: at.unwrap_or(Vector {
                components: Vec::new(),
                unit: None,
                span,
            }),
            options,
            span,
        }
    }

    fn feature_ref(&self, pair: Pair<'_, Rule>) -> FeatureRef {
        let span = self.span(&pair);
        let mut idents = pair.into_inner().map(|p| self.ident(p));
        let fallback = Ident {
            name: String::new(),
            span,
        };
        FeatureRef {
            part: idents.next().unwrap_or_else(|| fallback.clone()),
            feature: idents.next().unwrap_or(fallback),
            span,
        }
    }

    fn option(&self, pair: Pair<'_, Rule>) -> OptionArg {
        let span = self.span(&pair);
        let mut key = Ident {
            name: String::new(),
            span,
        };
        let mut value = Value::Word(key.clone());
        for inner in pair.into_inner() {
            match inner.as_rule() {
                Rule::option_key => key = self.ident(inner),
                Rule::value => {
                    if let Some(v) = inner.into_inner().next() {
                        value = match v.as_rule() {
                            Rule::quantity => Value::Quantity(self.quantity(v)),
                            Rule::vector => Value::Vector(self.vector(v)),
                            Rule::string => {
                                let (text, span) = self.string(v);
                                Value::Text { text, span }
                            }
                            _ => Value::Word(self.ident(v)),
                        };
                    }
                }
                _ => {}
            }
        }
        OptionArg { key, value, span }
    }

    fn quantity(&self, pair: Pair<'_, Rule>) -> Quantity {
        let span = self.span(&pair);
        let mut value = f64::NAN;
        let mut text = String::new();
        let mut suffix = Suffix::None;
        for inner in pair.into_inner() {
            match inner.as_rule() {
                Rule::number => {
                    text = inner.as_str().to_string();
                    value = text.parse().unwrap_or(f64::NAN);
                }
                Rule::sigma_mark => suffix = Suffix::Sigma,
                Rule::unit => {
                    if let Some(unit) = Unit::from_symbol(inner.as_str()) {
                        suffix = Suffix::Unit(unit);
                    }
                }
                _ => {}
            }
        }
        Quantity {
            value,
            text,
            suffix,
            span,
        }
    }

    fn vector(&self, pair: Pair<'_, Rule>) -> Vector {
        let span = self.span(&pair);
        let mut components = Vec::new();
        let mut unit = None;
        for inner in pair.into_inner() {
            match inner.as_rule() {
                Rule::number => components.push(inner.as_str().parse().unwrap_or(f64::NAN)),
                Rule::unit => unit = Unit::from_symbol(inner.as_str()),
                _ => {}
            }
        }
        Vector {
            components,
            unit,
            span,
        }
    }

    fn string(&self, pair: Pair<'_, Rule>) -> (String, Span) {
        let span = self.span(&pair);
        let text = pair
            .into_inner()
            .next()
            .map(|p| p.as_str().to_string())
            .unwrap_or_default();
        (text, span)
    }

    fn step_ref(&self, pair: Pair<'_, Rule>) -> StepRef {
        let span = self.span(&pair);
        match pair.into_inner().next() {
            Some(inner) if inner.as_rule() == Rule::verb => StepRef::Verb(self.ident(inner)),
            Some(inner) => StepRef::Label(self.ident(inner)),
            None => StepRef::Label(Ident {
                name: String::new(),
                span,
            }),
        }
    }

    fn expect(&self, pairs: Vec<Pair<'_, Rule>>, span: Span) -> ExpectDecl {
        let empty = Ident {
            name: String::new(),
            span,
        };
        let mut kind = ExpectKind::Succeeds {
            step: StepRef::Label(empty.clone()),
        };
        let mut rate = None;
        for pair in pairs {
            match pair.as_rule() {
                Rule::expect_belief => {
                    let mut part = empty.clone();
                    let mut step = StepRef::Label(empty.clone());
                    let mut predicate = None;
                    let mut relative_to = None;
                    for inner in pair.into_inner() {
                        match inner.as_rule() {
                            Rule::ident => part = self.ident(inner),
                            Rule::relative_to => {
                                relative_to = inner
                                    .into_inner()
                                    .find(|p| p.as_rule() == Rule::ident)
                                    .map(|p| self.ident(p));
                            }
                            Rule::step_ref => step = self.step_ref(inner),
                            Rule::predicate => predicate = Some(self.predicate(inner)),
                            _ => {}
                        }
                    }
                    if let Some(predicate) = predicate {
                        kind = ExpectKind::Belief {
                            part,
                            relative_to,
                            step,
                            predicate: Box::new(predicate),
                        };
                    }
                }
                Rule::expect_succeeds => {
                    if let Some(step) = pair.into_inner().find(|p| p.as_rule() == Rule::step_ref) {
                        kind = ExpectKind::Succeeds {
                            step: self.step_ref(step),
                        };
                    }
                }
                Rule::rate => {
                    rate = pair
                        .into_inner()
                        .find(|p| p.as_rule() == Rule::quantity)
                        .map(|q| self.quantity(q));
                }
                _ => {}
            }
        }
        ExpectDecl { kind, rate }
    }

    fn predicate(&self, pair: Pair<'_, Rule>) -> Predicate {
        let span = self.span(&pair);
        let empty = Ident {
            name: String::new(),
            span,
        };
        let mut predicate = Predicate {
            function: empty.clone(),
            axis: empty,
            comparison: Comparison::AtMost,
            comparison_span: span,
            bound: Quantity {
                value: f64::NAN,
                text: String::new(),
                suffix: Suffix::None,
                span,
            },
            span,
        };
        for inner in pair.into_inner() {
            match inner.as_rule() {
                Rule::ident => predicate.function = self.ident(inner),
                Rule::word => predicate.axis = self.ident(inner),
                Rule::comparison => {
                    predicate.comparison_span = self.span(&inner);
                    predicate.comparison = match inner.as_str() {
                        "<" => Comparison::Below,
                        ">=" => Comparison::AtLeast,
                        ">" => Comparison::Above,
                        _ => Comparison::AtMost,
                    };
                }
                Rule::quantity => predicate.bound = self.quantity(inner),
                _ => {}
            }
        }
        predicate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunk_texts(source: &str) -> Vec<&str> {
        statement_chunks(source)
            .into_iter()
            .map(|s| &source[s.start..s.end])
            .collect()
    }

    #[test]
    fn chunks_split_at_line_ends_outside_braces() {
        let source =
            "task t # c\n\npart a = box(1 mm, 1 mm, 1 mm) {\n  pin p at (0,0,0) mm\n}\nrelease a\n";
        assert_eq!(
            chunk_texts(source),
            vec![
                "task t # c",
                "part a = box(1 mm, 1 mm, 1 mm) {\n  pin p at (0,0,0) mm\n}",
                "release a"
            ]
        );
    }

    #[test]
    fn an_unclosed_block_ends_at_the_next_statement() {
        let source =
            "part a = box(1 mm, 1 mm, 1 mm) {\n  pin p at (0,0,0) mm\nlocate a via camera\n";
        let chunks = chunk_texts(source);
        assert_eq!(chunks.len(), 2);
        assert_eq!(chunks[1], "locate a via camera");
    }

    #[test]
    fn a_hash_in_a_string_is_not_a_comment() {
        assert_eq!(strip_comment("cell \"a#b\" # c"), "cell \"a#b\" ");
    }
}
