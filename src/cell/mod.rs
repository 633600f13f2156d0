//! Cells: the hardware abstraction a task runs against.
//!
//! A cell speaks **measurements and poses, never beliefs**: a camera gives a
//! point cloud or a pose with the covariance its vendor's estimator reports;
//! a guarded move gives the contact it stopped on; a gripper gives its
//! finger width. The executor turns these into belief updates, so a
//! hardware integrator implements [`Cell`] without learning the estimators.
//!
//! All poses are `Isometry3<f64>` in the robot base frame unless the name
//! says otherwise (`camera_from_part`); all quantities are SI. A method
//! returns `Ok` with an outcome for whatever the world did (a contact, no
//! contact within the travel, a part that is not there) and `Err` only for
//! what went wrong with the cell itself.
//!
//! Shipped implementations: [`scripted::ScriptedCell`] (replays given
//! measurements, for tests) and the decorators [`recorder::Recorder`] (every
//! call and its result, time-stamped, to JSON) and
//! [`faults::FaultInjector`] (fail the Nth call of a kind), both on the
//! one forwarding mechanism of [`intercept`].

pub mod description;
pub mod faults;
pub mod intercept;
pub mod protocol;
pub mod recorder;
pub mod remote;
pub mod safety;
pub mod scripted;
pub mod serve;
pub mod sim;

pub use crate::model::{
    FeatureGeometry, FeatureShape, Intrinsics, MeshGeometry, PartGeometry, Station,
};
pub use description::{CellDescription, CellFile, CellKind, DescriptionError, RemoteDescription};

/// Why a cell could not be opened from its description.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The description names a kind this build cannot open.
    #[error("{0}")]
    NotAvailable(String),
    /// The scripted cell's script could not be read.
    #[error(transparent)]
    Script(#[from] scripted::ScriptError),
    /// The remote cell could not be reached or refused the session.
    #[error(transparent)]
    Remote(#[from] remote::ConnectError),
}

/// Opens the cell a description describes. `seed` seeds a simulated cell's
/// world (its true placements and its sensor noise).
pub fn open(description: &CellDescription, seed: u64) -> Result<Box<dyn Cell>, OpenError> {
    match description.kind {
        CellKind::Scripted => {
            let script = description.script.as_ref().ok_or_else(|| {
                OpenError::NotAvailable(
                    "a scripted cell needs `script = \"FILE.json\"`".to_string(),
                )
            })?;
            Ok(Box::new(scripted::ScriptedCell::load(script)?))
        }
        CellKind::Sim => Ok(Box::new(sim::SimCell::new(description, seed))),
        CellKind::Remote => {
            let remote = description.remote.as_ref().ok_or_else(|| {
                OpenError::NotAvailable(
                    "a remote cell is opened from its file (`kind = \"remote\"`, `address`)"
                        .to_string(),
                )
            })?;
            Ok(Box::new(remote::RemoteCell::connect(remote, Some(seed))?))
        }
        CellKind::Hardware => Err(OpenError::NotAvailable(format!(
            "{} is hardware: the command line links no hardware driver; implement `sigmatask::cell::Cell` for your robot and run the task from Rust (see examples/)",
            description.name
        ))),
    }
}

use nalgebra::{Isometry3, Matrix3, Point3, Unit, Vector3};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// What a camera reports about a part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Observation {
    /// A pose estimate with the covariance of its left perturbations
    /// (`R = exp([ξ_R]x) R̄` in the camera frame), as a vendor estimator
    /// reports it.
    Pose {
        /// The part's pose in the camera frame.
        camera_from_part: Isometry3<f64>,
        /// Covariance of the rotation perturbation (rad², camera axes).
        cov_rot: Matrix3<f64>,
        /// Covariance of the translation perturbation (m², camera axes).
        cov_trans: Matrix3<f64>,
    },
    /// The points of the visible surfaces, with what is known of the
    /// camera's calibration and noise.
    PointCloud {
        /// Points in the camera frame (m).
        points_in_camera: Vec<Point3<f64>>,
        /// The intrinsic calibration and its uncertainty.
        intrinsics: Intrinsics,
        /// σ of the depth noise along the viewing ray (m) at 1 m.
        depth_sigma: f64,
    },
}

/// Force and torque at the wrist, in the tool frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force (N).
    pub force: Vector3<f64>,
    /// Torque (N·m).
    pub torque: Vector3<f64>,
}

impl Wrench {
    /// No force, no torque.
    pub fn zero() -> Wrench {
        Wrench {
            force: Vector3::zeros(),
            torque: Vector3::zeros(),
        }
    }
}

/// When a motion stops: data, not a closure, so that a checker can validate
/// it and a simulator evaluate it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum StopCondition {
    /// The contact force along the motion (or press) axis exceeds this (N).
    ForceAbove {
        /// Threshold (N).
        newtons: f64,
    },
    /// The tool moved this far along the press axis beyond where the path
    /// holds it (m): the pin dropped into a hole.
    DepthDrop {
        /// Drop (m).
        metres: f64,
    },
    /// The force along the press axis stayed within `[min, max]` for `hold` s.
    ForceBand {
        /// Lower bound (N).
        min: f64,
        /// Upper bound (N).
        max: f64,
        /// How long (s).
        hold: f64,
    },
    /// The motion took this long (s).
    Timeout {
        /// Limit (s).
        seconds: f64,
    },
    /// Whichever comes first.
    Any(Vec<StopCondition>),
}

/// A straight motion that stops on contact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GuardedMove {
    /// The direction of motion, in the base frame.
    pub direction: Unit<Vector3<f64>>,
    /// The farthest it may go (m).
    pub travel: f64,
    /// Speed (m/s).
    pub speed: f64,
    /// When to stop.
    pub stop: StopCondition,
}

/// What a guarded move found. A contact is the success of the move.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum GuardedOutcome {
    /// It stopped on a contact.
    Contact {
        /// Where the tool stopped.
        base_from_tool: Isometry3<f64>,
        /// The wrist wrench when it stopped.
        wrench: Wrench,
        /// How far it went (m).
        travelled: f64,
    },
    /// It went the whole travel without touching anything.
    NoContact {
        /// Where the tool stopped.
        base_from_tool: Isometry3<f64>,
    },
}

/// A path followed under force control: the tool tracks the waypoints in
/// the plane normal to `press_axis` and presses along it with `press_force`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompliantPath {
    /// The tool positions to pass, in the base frame (m).
    pub waypoints_in_base: Vec<Point3<f64>>,
    /// Path speed (m/s).
    pub speed: f64,
    /// Press force (N).
    pub press_force: f64,
    /// The press direction, in the base frame.
    pub press_axis: Unit<Vector3<f64>>,
}

/// Why a compliant path stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum StopReason {
    /// The depth dropped by at least the condition's value.
    DepthDrop {
        /// The measured drop (m).
        metres: f64,
    },
    /// The force rose above the condition's value.
    ForceAbove {
        /// The measured force (N).
        newtons: f64,
    },
    /// The force stayed in the band.
    ForceBand,
    /// Time ran out.
    Timeout {
        /// Elapsed (s).
        seconds: f64,
    },
}

/// What following a compliant path did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PathOutcome {
    /// A stop condition fired.
    Stopped {
        /// The waypoint being approached when it fired.
        at_index: usize,
        /// Where the tool was.
        base_from_tool: Isometry3<f64>,
        /// The wrist wrench.
        wrench: Wrench,
        /// Which condition.
        reason: StopReason,
    },
    /// The whole path was followed.
    Completed {
        /// Where the tool ended.
        base_from_tool: Isometry3<f64>,
    },
}

/// What closing the gripper did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum GripOutcome {
    /// The fingers stopped on a part at this width (m).
    Holding {
        /// Finger width (m).
        width: f64,
    },
    /// The fingers closed on nothing.
    Empty {
        /// Finger width (m).
        width: f64,
    },
}

/// Cancels a running motion from another thread: every motion of the
/// [`Cell`] trait receives one, and a cell stops the motion (and answers
/// [`CellError::Cancelled`]) once it is set. Clones share one flag.
#[derive(Debug, Clone, Default)]
pub struct CancelToken(Arc<AtomicBool>);

/// Two tokens are equal when they share one flag.
impl PartialEq for CancelToken {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl CancelToken {
    /// A token not yet cancelled.
    pub fn new() -> CancelToken {
        CancelToken::default()
    }

    /// Asks every motion watching this token to stop.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// True once [`cancel`](Self::cancel) was called.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// What went wrong with a cell: faults, not outcomes. Carries the measured
/// numbers. [`Cancelled`](CellError::Cancelled) is the one that is not a
/// fault: the call stopped because its [`CancelToken`] was set.
#[derive(
    Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema, thiserror::Error,
)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum CellError {
    /// The call was cancelled through its token before it completed; the
    /// tool holds where it stopped.
    #[error("cancelled")]
    Cancelled,
    /// A motion or call exceeded its time limit.
    #[error("timed out after {after} s (limit {limit} s)")]
    Timeout {
        /// Elapsed (s).
        after: f64,
        /// The limit (s).
        limit: f64,
    },
    /// A force beyond the safety limit was measured.
    #[error("force limit exceeded: {measured} N (limit {limit} N)")]
    ForceLimit {
        /// Measured (N).
        measured: f64,
        /// The limit (N).
        limit: f64,
    },
    /// A speed beyond the safety limit was commanded.
    #[error("speed limit exceeded: {commanded} m/s commanded (limit {limit} m/s)")]
    SpeedLimit {
        /// Commanded (m/s).
        commanded: f64,
        /// The limit (m/s).
        limit: f64,
    },
    /// A pose outside the workspace was commanded.
    #[error("pose outside the workspace: xyz {xyz:?} m")]
    Workspace {
        /// The commanded position (m).
        xyz: [f64; 3],
    },
    /// The cell lacks what was asked.
    #[error("not supported by this cell: {capability}")]
    NotSupported {
        /// What is missing.
        capability: String,
    },
    /// A device reported an error.
    #[error("device error: {message}")]
    Device {
        /// The device's message.
        message: String,
    },
    /// A remote cell's server refused a message it could not read or
    /// accept (a wrong token, a malformed line, an unknown op, another
    /// session active).
    #[error("the cell server refused the request: {message}")]
    Protocol {
        /// What the server said.
        message: String,
    },
    /// The link to a remote cell failed (connection lost, no answer by the
    /// call's deadline). The server stops the cell when the link drops, and
    /// nothing is replayed: the run ends here.
    #[error("the link to the cell failed: {message}")]
    Link {
        /// What happened.
        message: String,
    },
}

/// The kinds of call a cell answers; the recorder and the fault injector
/// count calls by kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum CallKind {
    /// [`Cell::prepare`]
    Prepare,
    /// [`Cell::observe`]
    Observe,
    /// [`Cell::calibration_stations`]
    CalibrationStations,
    /// [`Cell::move_to`]
    MoveTo,
    /// [`Cell::guarded_move`]
    GuardedMove,
    /// [`Cell::follow_compliant`]
    FollowCompliant,
    /// [`Cell::tool_pose`]
    ToolPose,
    /// [`Cell::open_gripper`]
    OpenGripper,
    /// [`Cell::close_gripper`]
    CloseGripper,
    /// [`Cell::deploy_probe`]
    DeployProbe,
}

/// What a cell measured of its own motions over a run: the evidence that
/// no step pressed harder, moved faster or searched farther than the
/// cell's `[limits]` allow. A simulated cell knows it; hardware may report
/// it from its controller.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Extremes {
    /// The largest contact force at the tool (N): the wrist sensor's force,
    /// less its tare, at any physics step.
    pub max_contact_force_n: f64,
    /// The largest speed of the tool (m/s), measured, not commanded.
    pub max_tool_speed_m_s: f64,
    /// The farthest a compliant path took the tool from where it started,
    /// in the plane of the search (m).
    pub max_search_excursion_m: f64,
}

impl Extremes {
    /// The larger of each figure.
    pub fn max(self, other: Extremes) -> Extremes {
        Extremes {
            max_contact_force_n: self.max_contact_force_n.max(other.max_contact_force_n),
            max_tool_speed_m_s: self.max_tool_speed_m_s.max(other.max_tool_speed_m_s),
            max_search_excursion_m: self
                .max_search_excursion_m
                .max(other.max_search_excursion_m),
        }
    }
}

/// The cell's ground truth, where it knows it (simulation). Only the trace
/// reads it; no estimator ever does.
pub trait GroundTruth {
    /// The true pose of a part in the base frame.
    fn part_in_base(&self, part: &str) -> Option<Isometry3<f64>>;
    /// The true pose of a held part in the gripper frame.
    fn part_in_gripper(&self, part: &str) -> Option<Isometry3<f64>>;
    /// The true pose of a camera in the base frame.
    fn camera_in_base(&self, _camera: &str) -> Option<Isometry3<f64>> {
        None
    }
}

/// The hardware abstraction. Methods speak measurements and poses; see the
/// module documentation for the conventions.
///
/// Only [`name`](Cell::name), [`now`](Cell::now) and
/// [`observe`](Cell::observe) must be implemented: every other method has a
/// default body that answers [`CellError::NotSupported`] (or, for
/// [`prepare`](Cell::prepare), does nothing), so a camera-only cell writes
/// what it has. Every motion receives a [`CancelToken`] and stops, answering
/// [`CellError::Cancelled`], once it is set.
pub trait Cell {
    /// A short name for traces (`"sim"`, `"scripted"`, a robot's name).
    fn name(&self) -> &str;

    /// The cell clock (s): simulated time, or wall time on hardware.
    fn now(&self) -> f64;

    /// Makes the cell ready for a task with these parts (a simulator builds
    /// its world and draws the true placements; hardware checks it can see
    /// and reach them). Default: nothing to do.
    fn prepare(&mut self, _parts: &[PartGeometry]) -> Result<(), CellError> {
        Ok(())
    }

    /// What `camera` sees of `part`; `hint` is where the part is believed
    /// to be (base frame), for a camera that needs a region of interest.
    fn observe(
        &mut self,
        camera: &str,
        part: &PartGeometry,
        hint: Option<&Isometry3<f64>>,
    ) -> Result<Observation, CellError>;

    /// `n` robot/pattern pose pairs for hand-eye calibration of `camera`.
    fn calibration_stations(
        &mut self,
        _camera: &str,
        _n: usize,
    ) -> Result<Vec<Station>, CellError> {
        Err(not_supported("hand-eye calibration stations"))
    }

    /// Free motion of the tool to a pose.
    fn move_to(
        &mut self,
        _base_from_tool: &Isometry3<f64>,
        _speed: f64,
        _cancel: &CancelToken,
    ) -> Result<(), CellError> {
        Err(not_supported("an arm"))
    }

    /// A straight motion that stops on contact (a contact is `Ok`).
    fn guarded_move(
        &mut self,
        _motion: &GuardedMove,
        _cancel: &CancelToken,
    ) -> Result<GuardedOutcome, CellError> {
        Err(not_supported("guarded moves"))
    }

    /// Compliant path following, until a stop condition fires or the path
    /// ends.
    fn follow_compliant(
        &mut self,
        _path: &CompliantPath,
        _stop: &StopCondition,
        _cancel: &CancelToken,
    ) -> Result<PathOutcome, CellError> {
        Err(not_supported("compliant motion"))
    }

    /// The tool pose the robot reports.
    fn tool_pose(&mut self) -> Result<Isometry3<f64>, CellError> {
        Err(not_supported("an arm"))
    }

    /// Opens the fingers to `width` (m).
    fn open_gripper(&mut self, _width: f64) -> Result<(), CellError> {
        Err(not_supported("a gripper"))
    }

    /// Closes the fingers at `speed` (m/s) until they hold with `force` (N).
    fn close_gripper(&mut self, _speed: f64, _force: f64) -> Result<GripOutcome, CellError> {
        Err(not_supported("a gripper"))
    }

    /// Deploys the touch probe (`true`) or stows it. While deployed, the
    /// probe's tip (see the description's `[probe]`) is what a guarded
    /// move touches with.
    fn deploy_probe(&mut self, _deployed: bool) -> Result<(), CellError> {
        Err(not_supported("a touch probe"))
    }

    /// The ground truth, where the cell knows it.
    fn truth(&self) -> Option<&dyn GroundTruth> {
        None
    }

    /// The extremes of the run's motions so far, where the cell measures
    /// them.
    fn extremes(&self) -> Option<Extremes> {
        None
    }
}

/// The answer of a default method: the cell lacks `capability`.
fn not_supported(capability: &str) -> CellError {
    CellError::NotSupported {
        capability: capability.to_string(),
    }
}

/// A call to a cell, with its arguments: what an [`intercept::Intercept`]
/// sees, serialised by the recorder.
#[derive(Debug, Clone, Copy, Serialize)]
#[serde(tag = "op", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Call<'a> {
    /// [`Cell::prepare`]
    Prepare {
        /// The task's parts.
        parts: &'a [PartGeometry],
    },
    /// [`Cell::observe`]
    Observe {
        /// The camera.
        camera: &'a str,
        /// The part.
        part: &'a PartGeometry,
        /// Where the part is believed to be.
        hint: Option<&'a Isometry3<f64>>,
    },
    /// [`Cell::calibration_stations`]
    CalibrationStations {
        /// The camera.
        camera: &'a str,
        /// Stations asked for.
        n: usize,
    },
    /// [`Cell::move_to`]
    MoveTo {
        /// The goal.
        base_from_tool: &'a Isometry3<f64>,
        /// Speed (m/s).
        speed: f64,
    },
    /// [`Cell::guarded_move`]
    GuardedMove {
        /// The motion.
        motion: &'a GuardedMove,
    },
    /// [`Cell::follow_compliant`]
    FollowCompliant {
        /// The path.
        path: &'a CompliantPath,
        /// When to stop.
        stop: &'a StopCondition,
    },
    /// [`Cell::tool_pose`]
    ToolPose,
    /// [`Cell::open_gripper`]
    OpenGripper {
        /// Width (m).
        width: f64,
    },
    /// [`Cell::close_gripper`]
    CloseGripper {
        /// Speed (m/s).
        speed: f64,
        /// Force (N).
        force: f64,
    },
    /// [`Cell::deploy_probe`]
    DeployProbe {
        /// Deployed or stowed.
        deployed: bool,
    },
}

impl Call<'_> {
    /// Which kind of call.
    pub fn kind(&self) -> CallKind {
        match self {
            Call::Prepare { .. } => CallKind::Prepare,
            Call::Observe { .. } => CallKind::Observe,
            Call::CalibrationStations { .. } => CallKind::CalibrationStations,
            Call::MoveTo { .. } => CallKind::MoveTo,
            Call::GuardedMove { .. } => CallKind::GuardedMove,
            Call::FollowCompliant { .. } => CallKind::FollowCompliant,
            Call::ToolPose => CallKind::ToolPose,
            Call::OpenGripper { .. } => CallKind::OpenGripper,
            Call::CloseGripper { .. } => CallKind::CloseGripper,
            Call::DeployProbe { .. } => CallKind::DeployProbe,
        }
    }
}

/// A boxed cell is a cell, so decorators can wrap `Box<dyn Cell>`.
impl<C: Cell + ?Sized> Cell for Box<C> {
    fn name(&self) -> &str {
        (**self).name()
    }

    fn now(&self) -> f64 {
        (**self).now()
    }

    fn prepare(&mut self, parts: &[PartGeometry]) -> Result<(), CellError> {
        (**self).prepare(parts)
    }

    fn observe(
        &mut self,
        camera: &str,
        part: &PartGeometry,
        hint: Option<&Isometry3<f64>>,
    ) -> Result<Observation, CellError> {
        (**self).observe(camera, part, hint)
    }

    fn calibration_stations(&mut self, camera: &str, n: usize) -> Result<Vec<Station>, CellError> {
        (**self).calibration_stations(camera, n)
    }

    fn move_to(
        &mut self,
        base_from_tool: &Isometry3<f64>,
        speed: f64,
        cancel: &CancelToken,
    ) -> Result<(), CellError> {
        (**self).move_to(base_from_tool, speed, cancel)
    }

    fn guarded_move(
        &mut self,
        motion: &GuardedMove,
        cancel: &CancelToken,
    ) -> Result<GuardedOutcome, CellError> {
        (**self).guarded_move(motion, cancel)
    }

    fn follow_compliant(
        &mut self,
        path: &CompliantPath,
        stop: &StopCondition,
        cancel: &CancelToken,
    ) -> Result<PathOutcome, CellError> {
        (**self).follow_compliant(path, stop, cancel)
    }

    fn tool_pose(&mut self) -> Result<Isometry3<f64>, CellError> {
        (**self).tool_pose()
    }

    fn open_gripper(&mut self, width: f64) -> Result<(), CellError> {
        (**self).open_gripper(width)
    }

    fn close_gripper(&mut self, speed: f64, force: f64) -> Result<GripOutcome, CellError> {
        (**self).close_gripper(speed, force)
    }

    fn deploy_probe(&mut self, deployed: bool) -> Result<(), CellError> {
        (**self).deploy_probe(deployed)
    }

    fn truth(&self) -> Option<&dyn GroundTruth> {
        (**self).truth()
    }

    fn extremes(&self) -> Option<Extremes> {
        (**self).extremes()
    }
}
