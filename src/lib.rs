//! # sigmatask
//!
//! Robotic assembly under uncertainty: a small task language whose executor
//! tracks the uncertainty of every part's pose through every step.
//!
//! The pipeline: text → [`syntax`] (AST with spans) → [`check`] (typed
//! [`check::Task`], every error at once) → [`exec`] (beliefs of [`belief`]
//! threaded through each step, against a [`cell::Cell`]) → [`exec::Trace`].
//!
//! ```
//! use nalgebra::{Isometry3, Matrix3};
//! use sigmatask::cell::{scripted::ScriptedCell, Observation};
//! use sigmatask::exec::{run, ExecConfig, RunOutcome};
//!
//! let source = "\
//! task demo
//! part obj1 = box(20 mm, 50 mm, 110 mm) fixed
//! locate obj1 via camera
//! expect obj1 after locate: sigma(x) <= 3 mm
//! ";
//! // Parse and check: every error at once, or a typed task.
//! let compiled = sigmatask::compile(source, None);
//! assert!(compiled.diagnostics.is_empty());
//! let task = compiled.task.expect("the task checks");
//!
//! // Run it against a cell: here one that replays a camera's pose estimate.
//! let estimate = Observation::Pose {
//!     camera_from_part: Isometry3::translation(0.0, 0.0, 1.0),
//!     cov_rot: Matrix3::identity() * 1e-6,
//!     cov_trans: Matrix3::identity() * 1e-6,
//! };
//! let mut cell = ScriptedCell::new().with_observation("obj1", estimate);
//! let trace = run(&task, &compiled.cell, &mut cell, &ExecConfig::default()).unwrap();
//! assert_eq!(trace.outcome, RunOutcome::Succeeded);
//! assert!(trace.steps[0].parts["obj1"].sigma_part_frame.x_m < 3e-3);
//! ```

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod belief;
pub mod calibration;
pub mod campaign;
pub mod cell;
pub mod check;
pub mod diagnostic;
pub mod estimate;
pub mod exec;
pub mod plot;
pub mod search;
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

/// A cell file's parse error also drawn where it is in the file.
fn in_the_cell_file(
    diagnostic: diagnostic::Diagnostic,
    error: &cell::description::DescriptionError,
    file: &Path,
    shown: &str,
) -> diagnostic::Diagnostic {
    let cell::description::DescriptionError::Parse {
        span: Some(span),
        message,
        ..
    } = error
    else {
        return diagnostic;
    };
    match std::fs::read_to_string(file) {
        Ok(text) => diagnostic.with_elsewhere(diagnostic::Elsewhere {
            name: shown.to_string(),
            text,
            span: syntax::Span::new(span.start, span.end),
            label: message.clone(),
        }),
        Err(_) => diagnostic,
    }
}

/// What the checker needs of a cell description.
pub fn cell_facts(cell: &cell::CellDescription) -> check::CellFacts {
    check::CellFacts {
        name: cell.name.clone(),
        cameras: cell.cameras.iter().map(|c| c.name.clone()).collect(),
        gripper_max_opening: cell.gripper.max_opening_m,
    }
}

/// Parses and checks a task. `task_path` is where the source came from: a
/// `cell "PATH"` statement is read relative to its folder (or to the current
/// folder when `None`). Without a `cell` statement the task is checked
/// against the built-in simulated cell.
pub fn compile(source: &str, task_path: Option<&Path>) -> Compiled {
    compile_in(source, task_path, None)
}

/// Like [`compile`], but against the cell description at `cell_path`
/// (`run --cell`), whatever the task's `cell` statement says.
pub fn compile_in(source: &str, task_path: Option<&Path>, cell_path: Option<&Path>) -> Compiled {
    let parsed = syntax::parse(source);
    let mut diagnostics = parsed.diagnostics;
    let mut cell = cell::CellDescription::builtin();
    let cell_statement = parsed.file.statements.iter().find_map(|s| match &s.kind {
        syntax::ast::StatementKind::Cell { path, path_span } => Some((path.clone(), *path_span)),
        _ => None,
    });
    if let Some(path) = cell_path {
        match cell::CellDescription::load(path) {
            Ok(loaded) => cell = loaded,
            Err(error) => diagnostics.push(in_the_cell_file(
                diagnostic::Diagnostic::error(check::codes::cell_file, error.to_string())
                    .with_label(syntax::Span::new(0, 0), "the cell given with --cell")
                    .with_help("see tasks/cells/ for examples"),
                &error,
                path,
                &path.display().to_string(),
            )),
        }
    } else if let Some((path, span)) = cell_statement {
        let folder = task_path
            .and_then(Path::parent)
            .unwrap_or_else(|| Path::new(""));
        match cell::CellDescription::load_as(&folder.join(&path), &path) {
            Ok(loaded) => cell = loaded,
            Err(error) => diagnostics.push(in_the_cell_file(
                diagnostic::Diagnostic::error(check::codes::cell_file, error.to_string())
                    .with_label(span, "this cell description")
                    .with_help(
                        "the path is relative to the task file; see tasks/cells/ for examples",
                    ),
                &error,
                &folder.join(&path),
                &path,
            )),
        }
    }
    let checked = check::check(&parsed.file, source, &cell_facts(&cell));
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
