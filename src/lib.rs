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
//! use sigmatask::{ExecConfig, Observation, RunOutcome};
//! use sigmatask::cell::scripted::ScriptedCell;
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
//!
//! // Run it against a cell: here one that replays a camera's pose estimate.
//! let estimate = Observation::Pose {
//!     camera_from_part: Isometry3::translation(0.0, 0.0, 1.0),
//!     cov_rot: Matrix3::identity() * 1e-6,
//!     cov_trans: Matrix3::identity() * 1e-6,
//! };
//! let mut cell = ScriptedCell::new().with_observation("obj1", estimate);
//! let done = compiled.run(&mut cell, &ExecConfig::default()).unwrap();
//! assert_eq!(done.trace.outcome, RunOutcome::Succeeded);
//! // The final belief of each part, as a Gaussian in the base.
//! let obj1 = done.gaussian("obj1").unwrap();
//! assert!(obj1.cov_trans()[(0, 0)].sqrt() < 3e-3);
//! ```

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod belief;
pub mod calibration;
pub mod cell;
pub mod check;
pub mod diagnostic;
pub mod estimate;
pub mod exec;
pub mod geometry;
pub mod model;
pub mod plan;
pub mod record;
pub mod search;
pub mod span;
pub mod stats;
pub mod suggest;
pub mod syntax;

/// The command line's campaigns: not part of the library's API.
#[doc(hidden)]
pub mod campaign;
/// The command line's pictures: not part of the library's API.
#[doc(hidden)]
pub mod plot;

pub use belief::{Particles, PoseGaussian};
pub use cell::{CancelToken, Cell, CellDescription, CellError, GroundTruth, Observation};
pub use diagnostic::Diagnostic;
pub use exec::{
    BeliefStore, ExecConfig, ExecError, Frame, PartBelief, RunOutcome, StepOutcome, Trace,
};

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

/// A finished run: its trace and every part's belief at its end.
#[derive(Debug, Clone)]
pub struct Run {
    /// The trace, step by step.
    pub trace: Trace,
    /// Every part's belief when the run ended (also after a failed step: the
    /// beliefs as the last step that ran left them).
    pub beliefs: BeliefStore,
}

impl Run {
    /// A part's final belief as a Gaussian in its frame (base, or gripper
    /// for a held part): particles are fitted by their moments.
    pub fn gaussian(&self, part: &str) -> Option<PoseGaussian> {
        self.beliefs
            .gaussian(part, &belief::FitConfig::default(), None)
            .map(|(_, g)| g)
    }
}

/// Why a compiled task did not run.
#[derive(Debug, Clone, thiserror::Error)]
pub enum RunError {
    /// The task has errors, or steps this build cannot run: nothing moved.
    #[error("the task cannot run: {} error(s)", .0.iter().filter(|d| d.is_error()).count())]
    Refused(Vec<Diagnostic>),
    /// Misuse during the run (a description that cannot serve the task).
    #[error(transparent)]
    Exec(#[from] ExecError),
}

impl Compiled {
    /// Every diagnostic of the task, then one for each step this build
    /// cannot run ([`exec::preflight`]): the task runs when none is an
    /// error.
    pub fn preflight(&self) -> Vec<Diagnostic> {
        let mut diagnostics = self.diagnostics.clone();
        if let Some(task) = &self.task {
            diagnostics.extend(exec::preflight(task));
        }
        diagnostics
    }

    /// Runs the checked task against `cell` with the description it was
    /// checked against. Nothing moves unless the task checked and every
    /// step can run in this build (the preflight is part of the run); the
    /// result holds the trace and every part's final belief.
    pub fn run(&self, cell: &mut dyn Cell, config: &ExecConfig) -> Result<Run, RunError> {
        let diagnostics = self.preflight();
        let task = match &self.task {
            Some(task) if !diagnostics.iter().any(Diagnostic::is_error) => task,
            _ => return Err(RunError::Refused(diagnostics)),
        };
        let (trace, beliefs) = exec::execute(task, &self.cell, cell, config)?;
        Ok(Run { trace, beliefs })
    }
}

/// The largest part file read (bytes): 5 million facets of binary STL.
const PART_FILE_LIMIT: u64 = 250_000_000;

/// A part file's bytes: a regular file, no larger than the limit.
fn read_part_file(path: &Path) -> Result<Vec<u8>, String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file".to_string());
    }
    if meta.len() > PART_FILE_LIMIT {
        return Err(format!(
            "{} MB, larger than the {} MB a part file may have",
            meta.len() / 1_000_000,
            PART_FILE_LIMIT / 1_000_000
        ));
    }
    std::fs::read(path).map_err(|e| e.to_string())
}

/// Why a cell file gave no description.
enum LoadError {
    Description(cell::description::DescriptionError),
    Remote(cell::remote::ConnectError),
}

/// A cell file's description: read from the file, or, for a remote cell,
/// from its server's answer to hello.
fn load_cell(file: &Path, shown: &str) -> Result<cell::CellDescription, LoadError> {
    match cell::CellDescription::load_file(file, shown).map_err(LoadError::Description)? {
        cell::CellFile::Local(description) => Ok(*description),
        cell::CellFile::Remote(remote) => cell::remote::facts(&remote).map_err(LoadError::Remote),
    }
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
        has_table: cell.table.is_some(),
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
    let remote_help = "the facts of a remote cell come from its server: start it (`sigmatask serve`, or python3 -m sigmatask_cell.mock) and check `address` and `token_file`";
    if let Some(path) = cell_path {
        match load_cell(path, &path.display().to_string()) {
            Ok(loaded) => cell = loaded,
            Err(LoadError::Description(error)) => diagnostics.push(in_the_cell_file(
                diagnostic::Diagnostic::error(check::codes::cell_file, error.to_string())
                    .with_label(syntax::Span::new(0, 0), "the cell given with --cell")
                    .with_help("see tasks/cells/ for examples"),
                &error,
                path,
                &path.display().to_string(),
            )),
            Err(LoadError::Remote(error)) => diagnostics.push(
                diagnostic::Diagnostic::error(check::codes::cell_file, error.to_string())
                    .with_label(syntax::Span::new(0, 0), "the cell given with --cell")
                    .with_help(remote_help),
            ),
        }
    } else if let Some((path, span)) = cell_statement {
        let folder = task_path
            .and_then(Path::parent)
            .unwrap_or_else(|| Path::new(""));
        match load_cell(&folder.join(&path), &path) {
            Ok(loaded) => cell = loaded,
            Err(LoadError::Description(error)) => diagnostics.push(in_the_cell_file(
                diagnostic::Diagnostic::error(check::codes::cell_file, error.to_string())
                    .with_label(span, "this cell description")
                    .with_help(
                        "the path is relative to the task file; see tasks/cells/ for examples",
                    ),
                &error,
                &folder.join(&path),
                &path,
            )),
            Err(LoadError::Remote(error)) => diagnostics.push(
                diagnostic::Diagnostic::error(check::codes::cell_file, error.to_string())
                    .with_label(span, "this remote cell")
                    .with_help(remote_help),
            ),
        }
    }
    let folder = task_path
        .and_then(Path::parent)
        .unwrap_or_else(|| Path::new(""));
    let mut files = check::Files::default();
    for path in check::named_files(&parsed.file) {
        files.insert(&path, read_part_file(&folder.join(&path)));
    }
    let checked = check::check_with_files(&parsed.file, source, &cell_facts(&cell), &files);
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
