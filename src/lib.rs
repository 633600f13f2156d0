//! # sigmatask
//!
//! Robotic assembly under uncertainty: a small task language whose executor
//! tracks the uncertainty of every part's pose through every step.
//!
//! The pipeline: text → [`syntax`] (AST with spans) → [`check`] (typed
//! [`check::Task`], every error at once) → executor (beliefs of [`belief`]
//! threaded through each step, against a cell).
//!
//! ```
//! let source = "\
//! task demo
//! part obj1 = box(20 mm, 50 mm, 110 mm) fixed
//! locate obj1 via camera
//! ";
//! let compiled = sigmatask::compile(source, None);
//! assert!(compiled.diagnostics.is_empty());
//! let task = compiled.task.expect("the task checks");
//! assert_eq!(task.steps[0].verb(), "locate");
//! ```

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod belief;
pub mod cell;
pub mod check;
pub mod diagnostic;
pub mod suggest;
pub mod syntax;

use std::path::Path;

/// A task's source parsed and checked: the typed task when there is no
/// error, and every diagnostic of both stages.
#[derive(Debug, Clone)]
pub struct Compiled {
    /// Present exactly when no diagnostic is an error.
    pub task: Option<check::Task>,
    /// Syntax, cell-file and check diagnostics, in source order.
    pub diagnostics: Vec<diagnostic::Diagnostic>,
    /// The description of the cell the task was checked against.
    pub cell: cell::CellDescription,
}

/// Parses and checks a task. `task_path` is where the source came from: a
/// `cell "PATH"` statement is read relative to its folder (or to the current
/// folder when `None`). Without a `cell` statement the task is checked
/// against the built-in simulated cell.
pub fn compile(source: &str, task_path: Option<&Path>) -> Compiled {
    let parsed = syntax::parse(source);
    let mut diagnostics = parsed.diagnostics;
    let mut cell = cell::CellDescription::builtin();
    let cell_statement = parsed.file.statements.iter().find_map(|s| match &s.kind {
        syntax::ast::StatementKind::Cell { path, path_span } => Some((path.clone(), *path_span)),
        _ => None,
    });
    if let Some((path, span)) = cell_statement {
        let folder = task_path
            .and_then(Path::parent)
            .unwrap_or_else(|| Path::new(""));
        match cell::CellDescription::load(&folder.join(&path)) {
            Ok(loaded) => cell = loaded,
            Err(error) => diagnostics.push(
                diagnostic::Diagnostic::error(check::codes::cell_file, error.to_string())
                    .with_label(span, "this cell description")
                    .with_help(
                        "the path is relative to the task file; see tasks/cells/ for examples",
                    ),
            ),
        }
    }
    let checked = check::check(&parsed.file, source, &cell.facts());
    diagnostics.extend(checked.diagnostics);
    diagnostics.sort_by_key(|d| d.primary_span().map_or(0, |s| s.start));
    let task = if diagnostics.iter().any(diagnostic::Diagnostic::is_error) {
        None
    } else {
        checked.task
    };
    Compiled {
        task,
        diagnostics,
        cell,
    }
}
