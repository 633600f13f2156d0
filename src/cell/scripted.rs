//! A cell that replays measurements given in advance: for tests of the
//! executor and of the steps without physics, and for replaying a recorded
//! run offline through the estimators.
//!
//! Each kind of call answers from its own queue, in order; observations are
//! queued per part. A call whose queue is empty is a [`CellError::Device`]
//! fault ("script exhausted"), so a test that expects fewer calls fails
//! loudly. The clock advances by a fixed, documented time per call.

use super::description::PoseDescription;
use super::*;
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::path::Path;

/// Seconds a scripted call takes on the cell clock.
pub mod durations {
    /// An observation.
    pub const OBSERVE: f64 = 0.5;
    /// Closing or opening the gripper.
    pub const GRIPPER: f64 = 1.0;
    /// A compliant path whose script gives no time.
    pub const PATH: f64 = 1.0;
}

/// A scripted observation as a script file writes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScriptedPose {
    /// The part observed.
    pub part: String,
    /// The part's pose in the camera frame.
    pub camera_from_part: PoseDescription,
    /// Rotation covariance (rad², camera axes, row-major).
    pub cov_rot_rad2: [[f64; 3]; 3],
    /// Translation covariance (m², camera axes, row-major).
    pub cov_trans_m2: [[f64; 3]; 3],
}

/// The truth a script may carry, for NEES in traces.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScriptedTruth {
    /// True part poses in the base frame.
    #[serde(default)]
    pub parts_in_base: BTreeMap<String, PoseDescription>,
    /// True poses of held parts in the gripper frame.
    #[serde(default)]
    pub parts_in_gripper: BTreeMap<String, PoseDescription>,
}

/// A script file (JSON).
///
/// ```json
/// { "observations": [ { "part": "obj1",
///       "camera_from_part": { "xyz_m": [0.0, 0.0, 1.0], "quat_wxyz": [1, 0, 0, 0] },
///       "cov_rot_rad2": [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-4]],
///       "cov_trans_m2": [[1e-6, 0, 0], [0, 1e-6, 0], [0, 0, 4e-6]] } ],
///   "grips": [ { "Holding": { "width": 0.0199 } } ],
///   "truth": { "parts_in_base": { "obj1": { "xyz_m": [0.7, 0, 0.0], "quat_wxyz": [1, 0, 0, 0] } } } }
/// ```
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Script {
    /// Pose observations, in order per part.
    #[serde(default)]
    pub observations: Vec<ScriptedPose>,
    /// Gripper closings.
    #[serde(default)]
    pub grips: Vec<GripOutcome>,
    /// Guarded moves.
    #[serde(default)]
    pub guarded: Vec<GuardedOutcome>,
    /// Compliant paths.
    #[serde(default)]
    pub paths: Vec<PathOutcome>,
    /// Hand-eye stations, one list per `calibration_stations` call.
    #[serde(default)]
    pub stations: Vec<Vec<Station>>,
    /// The truth, when the script knows it.
    #[serde(default)]
    pub truth: Option<ScriptedTruth>,
}

/// The replaying cell.
#[derive(Debug, Clone, Default)]
pub struct ScriptedCell {
    observations: HashMap<String, VecDeque<Observation>>,
    grips: VecDeque<GripOutcome>,
    guarded: VecDeque<GuardedOutcome>,
    paths: VecDeque<PathOutcome>,
    stations: VecDeque<Vec<Station>>,
    truth: Option<Truth>,
    clock: f64,
    tool: Isometry3<f64>,
}

/// A fixed ground truth.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Truth {
    /// True part poses in the base frame.
    pub parts_in_base: HashMap<String, Isometry3<f64>>,
    /// True held-part poses in the gripper frame.
    pub parts_in_gripper: HashMap<String, Isometry3<f64>>,
}

impl GroundTruth for Truth {
    fn part_in_base(&self, part: &str) -> Option<Isometry3<f64>> {
        self.parts_in_base.get(part).copied()
    }

    fn part_in_gripper(&self, part: &str) -> Option<Isometry3<f64>> {
        self.parts_in_gripper.get(part).copied()
    }
}

/// Why a script file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    /// The file could not be read.
    #[error("cannot read the script {path}: {source}")]
    Read {
        /// The path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The JSON does not fit the schema.
    #[error("{path} is not a valid script: {message}")]
    Parse {
        /// The path.
        path: String,
        /// What serde said.
        message: String,
    },
}

fn matrix(m: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| m[i][j])
}

impl ScriptedCell {
    /// An empty script: every call fails with "script exhausted" until
    /// measurements are added.
    pub fn new() -> ScriptedCell {
        ScriptedCell::default()
    }

    /// A cell replaying a script.
    pub fn from_script(script: Script) -> ScriptedCell {
        let mut cell = ScriptedCell::new();
        for o in script.observations {
            cell = cell.with_observation(
                &o.part,
                Observation::Pose {
                    camera_from_part: o.camera_from_part.isometry(),
                    cov_rot: matrix(&o.cov_rot_rad2),
                    cov_trans: matrix(&o.cov_trans_m2),
                },
            );
        }
        cell.grips = script.grips.into();
        cell.guarded = script.guarded.into();
        cell.paths = script.paths.into();
        cell.stations = script.stations.into();
        cell.truth = script.truth.map(|t| Truth {
            parts_in_base: t
                .parts_in_base
                .iter()
                .map(|(k, v)| (k.clone(), v.isometry()))
                .collect(),
            parts_in_gripper: t
                .parts_in_gripper
                .iter()
                .map(|(k, v)| (k.clone(), v.isometry()))
                .collect(),
        });
        cell
    }

    /// Reads a script file (JSON, see [`Script`]).
    pub fn load(path: &Path) -> Result<ScriptedCell, ScriptError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScriptError::Read {
            path: shown.clone(),
            source,
        })?;
        let script: Script = serde_json::from_str(&text).map_err(|e| ScriptError::Parse {
            path: shown,
            message: e.to_string(),
        })?;
        Ok(ScriptedCell::from_script(script))
    }

    /// Queues an observation of `part`.
    ///
    /// ```
    /// use nalgebra::{Isometry3, Matrix3};
    /// use sigmatask::cell::{Cell, Observation, PartGeometry};
    /// use sigmatask::cell::scripted::ScriptedCell;
    /// let seen = Observation::Pose { camera_from_part: Isometry3::identity(), cov_rot: Matrix3::zeros(), cov_trans: Matrix3::zeros() };
    /// let mut cell = ScriptedCell::new().with_observation("obj1", seen.clone());
    /// let part = PartGeometry { name: "obj1".into(), size: nalgebra::Vector3::repeat(0.02), fixed: false, features: vec![], mesh: None };
    /// assert_eq!(cell.observe("camera", &part, None).unwrap(), seen);
    /// assert!(cell.observe("camera", &part, None).is_err()); // the script is exhausted
    /// ```
    pub fn with_observation(mut self, part: &str, observation: Observation) -> ScriptedCell {
        self.observations
            .entry(part.to_string())
            .or_default()
            .push_back(observation);
        self
    }

    /// Queues a gripper closing.
    pub fn with_grip(mut self, grip: GripOutcome) -> ScriptedCell {
        self.grips.push_back(grip);
        self
    }

    /// Queues a guarded-move result.
    pub fn with_guarded(mut self, outcome: GuardedOutcome) -> ScriptedCell {
        self.guarded.push_back(outcome);
        self
    }

    /// Queues a compliant-path result.
    pub fn with_path(mut self, outcome: PathOutcome) -> ScriptedCell {
        self.paths.push_back(outcome);
        self
    }

    /// Sets the ground truth.
    pub fn with_truth(mut self, truth: Truth) -> ScriptedCell {
        self.truth = Some(truth);
        self
    }

    /// Sets the tool pose the robot reports until the next motion.
    pub fn with_tool_pose(mut self, base_from_tool: Isometry3<f64>) -> ScriptedCell {
        self.tool = base_from_tool;
        self
    }
}

fn exhausted(what: &str) -> CellError {
    CellError::Device {
        message: format!("script exhausted: no more {what}"),
    }
}

impl Cell for ScriptedCell {
    fn name(&self) -> &str {
        "scripted"
    }

    fn now(&self) -> f64 {
        self.clock
    }

    fn observe(
        &mut self,
        _camera: &str,
        part: &PartGeometry,
        _hint: Option<&Isometry3<f64>>,
    ) -> Result<Observation, CellError> {
        self.clock += durations::OBSERVE;
        self.observations
            .get_mut(&part.name)
            .and_then(VecDeque::pop_front)
            .ok_or_else(|| exhausted(&format!("observations of `{}`", part.name)))
    }

    fn calibration_stations(
        &mut self,
        _camera: &str,
        _n: usize,
    ) -> Result<Vec<Station>, CellError> {
        self.stations
            .pop_front()
            .ok_or_else(|| exhausted("calibration stations"))
    }

    fn move_to(
        &mut self,
        base_from_tool: &Isometry3<f64>,
        speed: f64,
        cancel: &CancelToken,
    ) -> Result<(), CellError> {
        if cancel.is_cancelled() {
            return Err(CellError::Cancelled);
        }
        let distance = (base_from_tool.translation.vector - self.tool.translation.vector).norm();
        if speed > 0.0 {
            self.clock += distance / speed;
        }
        self.tool = *base_from_tool;
        Ok(())
    }

    fn guarded_move(
        &mut self,
        motion: &GuardedMove,
        cancel: &CancelToken,
    ) -> Result<GuardedOutcome, CellError> {
        if cancel.is_cancelled() {
            return Err(CellError::Cancelled);
        }
        let outcome = self
            .guarded
            .pop_front()
            .ok_or_else(|| exhausted("guarded moves"))?;
        let (tool, travelled) = match &outcome {
            GuardedOutcome::Contact {
                base_from_tool,
                travelled,
                ..
            } => (*base_from_tool, *travelled),
            GuardedOutcome::NoContact { base_from_tool } => (*base_from_tool, motion.travel),
        };
        if motion.speed > 0.0 {
            self.clock += travelled / motion.speed;
        }
        self.tool = tool;
        Ok(outcome)
    }

    fn follow_compliant(
        &mut self,
        _path: &CompliantPath,
        _stop: &StopCondition,
        cancel: &CancelToken,
    ) -> Result<PathOutcome, CellError> {
        if cancel.is_cancelled() {
            return Err(CellError::Cancelled);
        }
        let outcome = self
            .paths
            .pop_front()
            .ok_or_else(|| exhausted("compliant paths"))?;
        self.clock += durations::PATH;
        let (PathOutcome::Stopped { base_from_tool, .. }
        | PathOutcome::Completed { base_from_tool }) = &outcome;
        self.tool = *base_from_tool;
        Ok(outcome)
    }

    fn tool_pose(&mut self) -> Result<Isometry3<f64>, CellError> {
        Ok(self.tool)
    }

    fn open_gripper(&mut self, _width: f64) -> Result<(), CellError> {
        self.clock += durations::GRIPPER;
        Ok(())
    }

    fn close_gripper(&mut self, _speed: f64, _force: f64) -> Result<GripOutcome, CellError> {
        self.clock += durations::GRIPPER;
        self.grips
            .pop_front()
            .ok_or_else(|| exhausted("gripper closings"))
    }

    fn truth(&self) -> Option<&dyn GroundTruth> {
        self.truth.as_ref().map(|t| t as &dyn GroundTruth)
    }
}
