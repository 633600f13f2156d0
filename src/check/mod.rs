//! The checker: AST → typed [`Task`], with every error at once.
//!
//! Consumes the AST of `syntax/` and the [`CellFacts`] of the cell the task
//! will run in; produces a [`Task`] (all quantities in SI, names resolved,
//! steps in order, defaults filled in) or the diagnostics that say why not.
//! It proves what LANGUAGE.md lists: names, units, counts, the belief
//! typestate (located before grasped, one part in the gripper, …), the
//! geometry of insertions and the sanity of expectations. It knows nothing
//! of beliefs' numbers, estimators or cells beyond their facts.

mod checker;
pub mod codes;
mod options;
mod task;
pub mod units;

pub use task::*;

use crate::diagnostic::Diagnostic;
use crate::syntax::ast::TaskFile;

/// The documented defaults of step options (SI).
pub mod defaults {
    /// `calibrate … pairs=`: robot/pattern pose pairs.
    pub const CALIBRATION_PAIRS: usize = 20;
    /// `locate … samples=`: Monte Carlo samples of the camera's uncertainty.
    pub const LOCATE_SAMPLES: usize = 200;
    /// `grasp … particles=`.
    pub const GRASP_PARTICLES: usize = 5000;
    /// `grasp … force=` (N).
    pub const GRASP_FORCE: f64 = 30.0;
    /// `grasp … sigma-width=` (m): the finger-width noise σ_d.
    pub const GRASP_SIGMA_WIDTH: f64 = 0.5e-3;
    /// `touch localize … touches=`.
    pub const TOUCHES: usize = 6;
    /// `touch localize … particles=`.
    pub const TOUCH_PARTICLES: usize = 2000;
    /// `insert … coverage=` (σ).
    pub const COVERAGE_SIGMA: f64 = 3.0;
    /// `insert … force=` (N): press force during the search.
    pub const INSERT_FORCE: f64 = 10.0;
    /// `insert … speed=` (m/s).
    pub const INSERT_SPEED: f64 = 2e-3;
    /// `insert … timeout=` (s).
    pub const INSERT_TIMEOUT: f64 = 120.0;
    /// `insert pins=N … rotate-bound=` (σ) when N > 1 and none is given.
    pub const ROTATE_BOUND_SIGMA: f64 = 3.0;
    /// `place … press=`: the contact force that stops the descent (N).
    pub const PLACE_PRESS: f64 = 5.0;
}

/// The result of checking: the typed task when there is no error, and every
/// diagnostic (errors and warnings) in source order.
#[derive(Debug, Clone, PartialEq)]
pub struct Checked {
    /// The task, present exactly when no diagnostic is an error.
    pub task: Option<Task>,
    /// Every diagnostic, sorted by position.
    pub diagnostics: Vec<Diagnostic>,
}

/// Checks a parsed task against the facts of its cell.
///
/// ```
/// use sigmatask::check::{check, CellFacts};
/// let source = "task t\npart a = box(20 mm, 50 mm, 110 mm)\nlocate a via camera\ngrasp a planar\n";
/// let facts = CellFacts { name: "a test cell".into(), cameras: vec!["camera".into()], gripper_max_opening: 0.085, has_table: true };
/// let parsed = sigmatask::syntax::parse(source);
/// let checked = check(&parsed.file, source, &facts);
/// let task = checked.task.expect("no errors");
/// assert_eq!(task.steps.len(), 2);
/// assert_eq!(task.parts[0].size.x, 0.02);
/// ```
pub fn check(file: &TaskFile, source: &str, facts: &CellFacts) -> Checked {
    checker::check(file, source, facts, &Files::default())
}

/// Like [`check`], with the bytes of the files the task names (its parts'
/// meshes), read by the caller: the checker proves them but reads nothing.
pub fn check_with_files(
    file: &TaskFile,
    source: &str,
    facts: &CellFacts,
    files: &Files,
) -> Checked {
    checker::check(file, source, facts, files)
}

/// The files a task names, by the path as written, each read or with the
/// reason it could not be.
#[derive(Debug, Clone, Default)]
pub struct Files {
    by_path: std::collections::HashMap<String, Result<std::sync::Arc<Vec<u8>>, String>>,
}

impl Files {
    /// Records what reading `path` (as written in the task) gave.
    pub fn insert(&mut self, path: &str, read: Result<Vec<u8>, String>) {
        self.by_path
            .insert(path.to_string(), read.map(std::sync::Arc::new));
    }

    /// What reading `path` gave; `None` when it was not read at all.
    pub fn get(&self, path: &str) -> Option<&Result<std::sync::Arc<Vec<u8>>, String>> {
        self.by_path.get(path)
    }
}

/// The files a parsed task names: each `mesh("PATH", …)`'s path, as written.
pub fn named_files(file: &TaskFile) -> Vec<String> {
    let mut paths = Vec::new();
    for statement in &file.statements {
        if let crate::syntax::ast::StatementKind::Part(part) = &statement.kind {
            if part.shape.name == "mesh" {
                for arg in &part.shape_args {
                    if let crate::syntax::ast::Value::Text { text, .. } = arg {
                        if !paths.contains(text) {
                            paths.push(text.clone());
                        }
                    }
                }
            }
        }
    }
    paths
}
