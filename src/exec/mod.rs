//! The executor: runs a checked task against a cell, threading every part's
//! belief through every step.
//!
//! Consumes a [`Task`] (from `check/`), a [`CellDescription`] (what is known
//! of the cell: camera poses, robot accuracy, limits), a [`Cell`] and an
//! [`ExecConfig`] with the run's seed. Produces a [`Trace`]: per step the
//! outcome, the times, the conversions and approximations, and the beliefs.
//! Expected failures (a hole not found, a measurement that contradicts the
//! belief, a refusal of the planner, a cell fault, a cancel) are step
//! outcomes; after one the executor sends no further command and returns
//! the partial trace. `Err` is kept for misuse (a description that cannot
//! serve the task).
//!
//! Step functions return `Result<StepOutcome, Stop>` and write what they
//! measured into their typed record as they go, so a cell fault or a
//! cancel propagates with `?` and the trace still holds the record so far.
//! Every cell call goes through [`Context`], which checks the run's
//! [`CancelToken`] first and hands it to every motion.

mod expect;
mod insert;
mod place;
mod relative;
mod steps;
pub mod store;
mod touch;
pub mod trace;

pub use store::{
    BeliefStore, CameraLink, Draws, Frame, PartBelief, Representation, RobotError, StepLog,
};
pub use trace::{
    ExpectationRecord, PartRecord, Refusal, RelativeRecord, RunOutcome, StepOutcome, StepRecord,
    Trace,
};

use crate::belief::{CorrelatedPose, FitConfig, PoseGaussian};
use crate::cell::{
    CancelToken, Cell, CellDescription, CellError, FeatureGeometry, FeatureShape, MeshGeometry,
    PartGeometry,
};
use crate::check::{FeatureKind, PartShape, StepKind, Task};
use crate::diagnostic::Diagnostic;
use crate::record::StepDetails;
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::time::Instant;

/// Options of a run, with documented defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct ExecConfig {
    /// The seed of every random draw the executor makes.
    pub seed: u64,
    /// How particles are fitted back to a Gaussian.
    pub fit: FitConfig,
    /// How far the tool retreats after a release (m). Default 0.05.
    pub retreat_m: f64,
    /// Speed of free motions (m/s), capped by the cell's limit. Default 0.1.
    pub free_speed_m_s: f64,
    /// Cancels the run from another thread (Ctrl-C): the motion in progress
    /// stops, and the run ends with [`RunOutcome::Cancelled`] and its
    /// partial trace. Every motion receives it.
    pub cancel: CancelToken,
    /// For comparison only: take every pair of parts as independent
    /// (no shared camera error between them), as the executor once did.
    /// Default false.
    pub independent: bool,
}

impl Default for ExecConfig {
    fn default() -> Self {
        ExecConfig {
            seed: 0,
            fit: FitConfig::default(),
            retreat_m: 0.05,
            free_speed_m_s: 0.1,
            cancel: CancelToken::new(),
            independent: false,
        }
    }
}

/// Misuse: the run cannot start or continue for reasons that are not the
/// world's doing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExecError {
    /// The cell description cannot serve the task.
    #[error("the cell description cannot serve this task: {0}")]
    Description(String),
    /// An invariant of the executor broke (a bug: please report it).
    #[error("internal error: {0}")]
    Internal(String),
}

/// Why a step ended before its end.
#[derive(Debug)]
pub(crate) enum Stop {
    /// The cell faulted.
    Fault(CellError),
    /// The run's token was cancelled.
    Cancelled,
    /// Misuse: the run cannot go on.
    Misuse(ExecError),
}

impl From<CellError> for Stop {
    fn from(error: CellError) -> Stop {
        match error {
            CellError::Cancelled => Stop::Cancelled,
            error => Stop::Fault(error),
        }
    }
}

impl From<ExecError> for Stop {
    fn from(error: ExecError) -> Stop {
        Stop::Misuse(error)
    }
}

/// What a step function writes as it goes: its log, the parts it acts on
/// and its typed record.
#[derive(Debug, Default)]
pub(crate) struct Step<R> {
    pub log: StepLog,
    pub subjects: Vec<String>,
    pub record: R,
}

/// The most pairs one insertion of this build inserts at once (the
/// language allows more; [`preflight`] refuses them before anything moves).
pub const MAX_PINS: usize = 2;

/// The steps this build can run, and why the others cannot.
pub fn unavailable_reason(kind: &StepKind) -> Option<&'static str> {
    match kind {
        StepKind::Locate { .. }
        | StepKind::Release { .. }
        | StepKind::Grasp { .. }
        | StepKind::Calibrate { .. }
        | StepKind::Touch { .. }
        | StepKind::Place { .. } => None,
        StepKind::Insert(insert) if insert.pairs.len() > MAX_PINS => {
            Some("insertion of more than two pins at once")
        }
        StepKind::Insert(_) => None,
    }
}

/// Before anything moves: a diagnostic for each step this build cannot run.
pub fn preflight(task: &Task) -> Vec<Diagnostic> {
    let mut diagnostics = Vec::new();
    for step in &task.steps {
        if let Some(what) = unavailable_reason(&step.kind) {
            diagnostics.push(
                Diagnostic::error(
                    "sigmatask::exec::not_available",
                    format!("`{}` is not available in this build", step.verb()),
                )
                .with_label(step.span, format!("needs {what}"))
                .with_help("this step's estimator has not landed yet; `sigmatask check` still checks the task"),
            );
        }
    }
    diagnostics
}

/// How far (m) a turned mesh may stray from itself and still be the same
/// part: above a bore's chords' sag (2.7 µm for a 64-gon of 2.25 mm),
/// well below any clearance.
const SYMMETRY_TOLERANCE_M: f64 = 50e-6;

/// The turns of a part's frame that map it onto itself, identity first.
/// A mesh part's are found geometrically, on its surface and its declared
/// pins and holes; a box part is treated as having
/// none, as it always was: its estimators keep its faces apart by the
/// prior they start from.
pub fn part_symmetries(part: &crate::check::Part) -> Vec<nalgebra::Isometry3<f64>> {
    match &part.shape {
        PartShape::Box(_) => vec![nalgebra::Isometry3::identity()],
        PartShape::Mesh(mesh) => {
            // Its declared pins and holes must map onto their like too.
            let keeps_features = |s: &nalgebra::Isometry3<f64>| {
                part.features.iter().all(|f| {
                    let moved = s * nalgebra::Point3::from(f.position_in_part);
                    part.features.iter().any(|g| {
                        g.kind == f.kind
                            && (g.radius - f.radius).abs() <= SYMMETRY_TOLERANCE_M
                            && (g.position_in_part - moved.coords).norm() <= SYMMETRY_TOLERANCE_M
                    })
                })
            };
            crate::geometry::symmetry::symmetries(mesh, SYMMETRY_TOLERANCE_M)
                .into_iter()
                .filter(keeps_features)
                .collect()
        }
    }
}

/// The geometry a cell needs of the task's parts.
pub fn part_geometry(task: &Task) -> Vec<PartGeometry> {
    task.parts
        .iter()
        .map(|p| PartGeometry {
            name: p.name.clone(),
            size: p.size,
            fixed: p.fixed,
            features: p
                .features
                .iter()
                .map(|f| FeatureGeometry {
                    name: f.name.clone(),
                    shape: match f.kind {
                        FeatureKind::Pin => FeatureShape::Pin,
                        FeatureKind::Hole => FeatureShape::Hole,
                    },
                    position: f.position_in_part,
                    radius: f.radius,
                    length: f.length,
                })
                .collect(),
            mesh: match &p.shape {
                PartShape::Box(_) => None,
                PartShape::Mesh(mesh) => Some(std::sync::Arc::new(MeshGeometry {
                    vertices: mesh.vertices().to_vec(),
                    triangles: mesh.triangles().to_vec(),
                })),
            },
        })
        .collect()
}

/// What a step function works with.
pub(crate) struct Context<'a> {
    pub description: &'a CellDescription,
    pub config: &'a ExecConfig,
    pub geometry: Vec<PartGeometry>,
    /// Each part's solid, as the checker proved it.
    pub shapes: Vec<PartShape>,
    /// Each part's symmetries ([`part_symmetries`]).
    pub symmetries: Vec<Vec<nalgebra::Isometry3<f64>>>,
    pub store: BeliefStore,
    pub rng: StdRng,
    cell: &'a mut dyn Cell,
    /// Wall time spent inside cell calls during the current step.
    cell_wall: f64,
    /// Camera poses calibrated during the run, which replace the
    /// description's.
    pub calibrated: std::collections::BTreeMap<String, CorrelatedPose>,
    /// Streams handed out by [`Context::side_rng`] so far.
    side_streams: u64,
}

impl Context<'_> {
    /// A generator of its own, seeded from the run's seed and how many
    /// were handed out before, for draws a step adds to a belief that no
    /// other draw depends on: drawing them from `rng` would shift every
    /// later draw of the run.
    pub fn side_rng(&mut self) -> StdRng {
        self.side_streams += 1;
        StdRng::seed_from_u64(
            self.config
                .seed
                .wrapping_mul(0xD1B5_4A32_D192_ED03)
                .wrapping_add(self.side_streams.wrapping_mul(0x9E37_79B9_7F4A_7C15)),
        )
    }

    /// Calls the cell with the run's cancel token, timing the call so that
    /// compute time excludes it. Once the token is cancelled no call
    /// reaches the cell.
    pub fn cell<T>(
        &mut self,
        call: impl FnOnce(&mut dyn Cell, &CancelToken) -> Result<T, CellError>,
    ) -> Result<T, Stop> {
        let cancel = &self.config.cancel;
        if cancel.is_cancelled() {
            return Err(Stop::Cancelled);
        }
        let start = Instant::now();
        let result = call(&mut *self.cell, cancel);
        self.cell_wall += start.elapsed().as_secs_f64();
        result.map_err(Stop::from)
    }

    /// The cell's clock.
    pub fn now(&self) -> f64 {
        self.cell.now()
    }

    /// The cell's ground truth, for the trace only.
    pub fn truth(&self) -> Option<&dyn crate::cell::GroundTruth> {
        self.cell.truth()
    }

    /// What the cell measured of its motions, for the trace only.
    pub fn cell_extremes(&self) -> Option<crate::cell::Extremes> {
        self.cell.extremes()
    }

    /// The camera's pose in the base: as calibrated during this run, or as
    /// the description gives it.
    pub fn camera_pose(&self, camera: &str) -> Result<PoseGaussian, ExecError> {
        if let Some(calibrated) = self.calibrated.get(camera) {
            return Ok(calibrated.marginal());
        }
        let description = self
            .description
            .camera(camera)
            .ok_or_else(|| ExecError::Description(format!("no camera `{camera}`")))?;
        let pose = description.base_from_camera.as_ref().ok_or_else(|| {
            ExecError::Description(format!(
                "camera `{camera}` has no `base_from_camera`: calibrate it and add the result to the cell file"
            ))
        })?;
        let (cov_rot, cov_trans) = description.covariances();
        PoseGaussian::new(pose.isometry(), cov_rot, cov_trans)
            .map_err(|e| ExecError::Description(format!("camera `{camera}`: {e}")))
    }
}

impl Context<'_> {
    /// The speed of free motions: the configured one within the cell's limit.
    pub fn free_speed(&self) -> f64 {
        self.config
            .free_speed_m_s
            .min(self.description.limits.max_speed_m_s)
    }

    /// Where the tool is when commanded to (or read at) `tool`, in the
    /// frame the cameras and the table are stated in: the arm's own frame
    /// (a hand-eye calibration, a survey with the probe), in which its
    /// absolute error (`robot.position_sigma_m`) cancels and its
    /// repeatability (`robot.repeatability_m`) remains.
    pub fn tool_belief(&self, tool: &nalgebra::Isometry3<f64>) -> Result<PoseGaussian, ExecError> {
        let robot = &self.description.robot;
        PoseGaussian::new(
            *tool,
            nalgebra::Matrix3::identity() * robot.orientation_sigma_rad.powi(2),
            nalgebra::Matrix3::identity() * robot.repeatability_m.powi(2),
        )
        .map_err(|e| ExecError::Description(format!("robot positioning uncertainty: {e}")))
    }

    /// `n` draws of the arm's error in its own frame, as
    /// [`tool_belief`](Self::tool_belief) states it (see [`RobotError`]).
    pub fn robot_errors(&mut self, n: usize) -> Vec<RobotError> {
        let robot = &self.description.robot;
        RobotError::draw(
            n,
            robot.orientation_sigma_rad,
            robot.repeatability_m,
            &mut self.rng,
        )
    }

    /// Held particles (gripper frame) in the base through the reported
    /// tool pose `tool`, each through the arm's error it was grasped with
    /// (the same error of the same arm: exact in distribution, no
    /// linearisation), or a fresh draw, said in `log`, when the belief does
    /// not keep one per particle. Returns the particles and the errors.
    pub(crate) fn through_tool(
        &mut self,
        name: &str,
        held: &crate::belief::Particles,
        kept: Option<Vec<RobotError>>,
        tool: &nalgebra::Isometry3<f64>,
        log: &mut StepLog,
    ) -> Result<(crate::belief::Particles, Vec<RobotError>), ExecError> {
        let errors = match kept {
            Some(errors) if errors.len() == held.len() => errors,
            _ => {
                log.approximations.push(format!(
                    "{name}: the arm's error at the grasp is not kept; drawn afresh"
                ));
                self.robot_errors(held.len())
            }
        };
        let poses = held
            .poses()
            .iter()
            .zip(&errors)
            .map(|(p, e)| e.apply(tool) * p)
            .collect();
        let particles =
            crate::belief::Particles::from_log_weights(poses, held.weights().log_values().to_vec())
                .map_err(|e| ExecError::Internal(e.to_string()))?;
        Ok((particles, errors))
    }

    /// The camera's pose in the base with the cross-covariance a
    /// calibration left (none for the description's own pose).
    pub fn camera_full(&self, camera: &str) -> Result<CorrelatedPose, ExecError> {
        if let Some(calibrated) = self.calibrated.get(camera) {
            return Ok(calibrated.clone());
        }
        let decoupled = self.camera_pose(camera)?;
        let cross = self
            .description
            .camera(camera)
            .map(|c| c.cross_covariance())
            .unwrap_or_default();
        if cross == nalgebra::Matrix3::zeros() {
            return Ok(CorrelatedPose::from_decoupled(&decoupled));
        }
        let mut cov = *CorrelatedPose::from_decoupled(&decoupled).cov();
        cov.fixed_view_mut::<3, 3>(0, 3).copy_from(&cross);
        cov.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&cross.transpose());
        CorrelatedPose::new(*decoupled.mean(), cov).map_err(|e| {
            ExecError::Description(format!("camera `{camera}`: its cross-covariance: {e}"))
        })
    }
}

/// Runs a task. The cell is prepared with the task's parts first; each step
/// then runs in order until one does not succeed.
///
/// ```
/// use nalgebra::{Isometry3, Matrix3};
/// use sigmatask::cell::Observation;
/// use sigmatask::cell::scripted::ScriptedCell;
/// use sigmatask::exec::{run, ExecConfig, RunOutcome};
/// let source = "task t\npart a = box(20 mm, 50 mm, 110 mm)\nlocate a via camera\nexpect a after locate: sigma(x) <= 5 mm\n";
/// let compiled = sigmatask::compile(source, None);
/// let task = compiled.task.expect("checks");
/// let seen = Observation::Pose { camera_from_part: Isometry3::translation(0.0, 0.0, 1.0), cov_rot: Matrix3::identity() * 1e-6, cov_trans: Matrix3::identity() * 1e-6 };
/// let mut cell = ScriptedCell::new().with_observation("a", seen);
/// let trace = run(&task, &compiled.cell, &mut cell, &ExecConfig::default()).unwrap();
/// assert_eq!(trace.outcome, RunOutcome::Succeeded);
/// ```
pub fn run(
    task: &Task,
    description: &CellDescription,
    cell: &mut dyn Cell,
    config: &ExecConfig,
) -> Result<Trace, ExecError> {
    execute(task, description, cell, config).map(|(trace, _)| trace)
}

/// Like [`run`], with every part's belief at the end of the run.
pub fn execute(
    task: &Task,
    description: &CellDescription,
    cell: &mut dyn Cell,
    config: &ExecConfig,
) -> Result<(Trace, BeliefStore), ExecError> {
    let geometry = part_geometry(task);
    let cell_name = cell.name().to_string();
    let mut steps_run: Vec<StepRecord> = Vec::new();
    let mut ctx = Context {
        description,
        config,
        geometry,
        shapes: task.parts.iter().map(|p| p.shape.clone()).collect(),
        symmetries: task.parts.iter().map(part_symmetries).collect(),
        store: BeliefStore::new(),
        rng: StdRng::seed_from_u64(config.seed),
        cell,
        cell_wall: 0.0,
        calibrated: Default::default(),
        side_streams: 0,
    };
    let relative_pairs = relative::pairs(task);
    let parts = ctx.geometry.clone();
    let prepared = ctx.cell(|c, _| c.prepare(&parts));
    if let Err(stop) = prepared {
        let outcome = stop_outcome(stop)?;
        steps_run.push(StepRecord {
            index: 0,
            label: None,
            verb: "prepare",
            line: 0,
            text: "prepare the cell".to_string(),
            outcome,
            cell_time_s: 0.0,
            compute_time_s: 0.0,
            cell_wall_time_s: 0.0,
            conversions: Vec::new(),
            approximations: Vec::new(),
            subjects: Vec::new(),
            parts: Default::default(),
            relative: Vec::new(),
            details: StepDetails::Prepare,
        });
    }
    for (index, step) in task.steps.iter().enumerate() {
        if steps_run.last().is_some_and(|s| !s.outcome.is_ok()) {
            break;
        }
        let cell_start = ctx.now();
        let wall_start = Instant::now();
        ctx.cell_wall = 0.0;
        let done = match &step.kind {
            StepKind::Locate {
                part,
                camera,
                samples,
            } => finish(&mut ctx, StepDetails::Locate, |ctx, out| {
                steps::locate(ctx, *part, camera, *samples, out)
            })?,
            StepKind::Release { part } => finish(&mut ctx, StepDetails::Release, |ctx, out| {
                steps::release(ctx, *part, out)
            })?,
            StepKind::Grasp {
                part,
                particles,
                force,
                sigma_width,
            } => finish(&mut ctx, StepDetails::Grasp, |ctx, out| {
                steps::grasp(ctx, *part, *particles, *force, *sigma_width, out)
            })?,
            StepKind::Touch {
                part,
                touches,
                particles,
            } => finish(&mut ctx, StepDetails::Touch, |ctx, out| {
                touch::touch(ctx, *part, *touches, *particles, out)
            })?,
            StepKind::Insert(insert) => finish(
                &mut ctx,
                |record| StepDetails::Insert(Box::new(record)),
                |ctx, out| insert::insert(ctx, insert, out),
            )?,
            StepKind::Calibrate { camera, pairs } => {
                finish(&mut ctx, StepDetails::Calibrate, |ctx, out| {
                    steps::calibrate(ctx, camera, *pairs, out)
                })?
            }
            StepKind::Place {
                part,
                surface,
                press,
                particles,
                force,
                sigma_width,
            } => finish(&mut ctx, StepDetails::Place, |ctx, out| {
                place::place(
                    ctx,
                    *part,
                    *surface,
                    *press,
                    steps::Squeeze {
                        particles: *particles,
                        force: *force,
                        sigma_width: *sigma_width,
                    },
                    out,
                )
            })?,
        };
        // The relative beliefs asked about; a fault reading the tool's
        // pose for them ends the run as any fault does.
        let (relative, done) = match relative::records(&mut ctx, &relative_pairs, index) {
            Ok(records) => (records, done),
            Err(stop) => {
                let outcome = stop_outcome(stop)?;
                let done = if done.outcome.is_ok() {
                    Done { outcome, ..done }
                } else {
                    done
                };
                (Vec::new(), done)
            }
        };
        let truth = ctx.truth();
        let parts = ctx
            .store
            .iter()
            .filter_map(|(name, belief)| {
                let symmetries = task
                    .part_named(name)
                    .map_or(&[][..], |p| &ctx.symmetries[p][..]);
                PartRecord::of(name, belief, truth, symmetries).map(|r| (name.clone(), r))
            })
            .collect();
        let compute = (wall_start.elapsed().as_secs_f64() - ctx.cell_wall).max(0.0);
        steps_run.push(StepRecord {
            index,
            label: step.label.clone(),
            verb: step.verb(),
            line: step.line,
            text: step.text.clone(),
            outcome: done.outcome,
            cell_time_s: ctx.now() - cell_start,
            compute_time_s: compute,
            cell_wall_time_s: ctx.cell_wall,
            conversions: done.log.conversions,
            approximations: done.log.approximations,
            subjects: done.subjects,
            parts,
            relative,
            details: done.details,
        });
    }
    let expectations = expect::evaluate(task, &steps_run);
    let failed = steps_run.last().map(|s| &s.outcome).filter(|o| !o.is_ok());
    let outcome = if let Some(failed) = failed {
        match failed {
            StepOutcome::Cancelled => RunOutcome::Cancelled,
            _ => RunOutcome::StepFailed,
        }
    } else if expectations.iter().all(|e| e.passed) {
        RunOutcome::Succeeded
    } else {
        RunOutcome::ExpectationFailed
    };
    let trace = Trace {
        task: task.name.clone(),
        seed: config.seed,
        cell: cell_name,
        outcome,
        steps: steps_run,
        expectations,
        extremes: ctx.cell_extremes(),
        limits: crate::cell::Extremes {
            max_contact_force_n: description.limits.max_force_n,
            max_tool_speed_m_s: description.limits.max_speed_m_s,
            max_search_excursion_m: description.limits.max_search_radius_m,
        },
    };
    Ok((trace, ctx.store))
}

/// A finished step: its outcome, log, subjects and record.
struct Done {
    outcome: StepOutcome,
    log: StepLog,
    subjects: Vec<String>,
    details: StepDetails,
}

/// The outcome a [`Stop`] ends a step with; misuse ends the run.
fn stop_outcome(stop: Stop) -> Result<StepOutcome, ExecError> {
    match stop {
        Stop::Fault(error) => Ok(StepOutcome::CellFault { error }),
        Stop::Cancelled => Ok(StepOutcome::Cancelled),
        Stop::Misuse(error) => Err(error),
    }
}

/// Runs one step function and turns what it wrote into a [`Done`]: a fault
/// or a cancel becomes the outcome, with the record as far as it got.
fn finish<R: Default>(
    ctx: &mut Context<'_>,
    wrap: impl FnOnce(R) -> StepDetails,
    body: impl FnOnce(&mut Context<'_>, &mut Step<R>) -> Result<StepOutcome, Stop>,
) -> Result<Done, ExecError> {
    let mut step = Step::default();
    let outcome = match body(ctx, &mut step) {
        Ok(outcome) => outcome,
        Err(stop) => stop_outcome(stop)?,
    };
    Ok(Done {
        outcome,
        log: step.log,
        subjects: step.subjects,
        details: wrap(step.record),
    })
}
