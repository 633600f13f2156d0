//! The syntax stage: task text → AST with byte spans, plus every syntax
//! error at once.
//!
//! Consumes source text; produces [`ast::TaskFile`] and diagnostics. Knows
//! nothing of units' meaning, names' resolution, beliefs or cells. Only
//! `parser.rs` sees pest.

pub mod ast;
mod parser;

pub use crate::span::Span;
pub use parser::{KEYWORDS, grammar_accepts_file};

use crate::diagnostic::Diagnostic;

/// The result of parsing: the statements that parsed, and a diagnostic for
/// each statement that did not.
#[derive(Debug, Clone, PartialEq)]
pub struct Parsed {
    /// The AST of every statement without a syntax error.
    pub file: ast::TaskFile,
    /// One diagnostic per statement with a syntax error, in source order.
    pub diagnostics: Vec<Diagnostic>,
}

/// Parses a task's source text. Never panics; never stops at the first error.
///
/// ```
/// let parsed = sigmatask::syntax::parse("task demo\nrelease obj1\n");
/// assert!(parsed.diagnostics.is_empty());
/// assert_eq!(parsed.file.statements.len(), 2);
///
/// let parsed = sigmatask::syntax::parse("task demo\nrelease\ngrasp planar\n");
/// assert_eq!(parsed.diagnostics.len(), 2);
/// ```
pub fn parse(source: &str) -> Parsed {
    parser::parse(source)
}
