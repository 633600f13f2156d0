//! A decorator that records every call to a cell and its result, with the
//! cell time, as JSON: a real run can be replayed through the estimators
//! offline, and a test can check what the executor commanded.

use super::*;
use serde_json::{Value, json};

/// One call and its result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Record {
    /// Cell time when the call returned (s).
    pub time_s: f64,
    /// Which call.
    pub call: CallKind,
    /// Its arguments.
    pub request: Value,
    /// `{"ok": …}` or `{"error": …}`.
    pub response: Value,
}

/// Records every call to the wrapped cell.
pub struct Recorder<C> {
    inner: C,
    records: Vec<Record>,
}

impl<C: Cell> Recorder<C> {
    /// Wraps a cell.
    pub fn new(inner: C) -> Recorder<C> {
        Recorder {
            inner,
            records: Vec::new(),
        }
    }

    /// Every call so far, in order.
    pub fn records(&self) -> &[Record] {
        &self.records
    }

    /// The calls as one JSON array.
    pub fn to_json(&self) -> Value {
        serde_json::to_value(&self.records).unwrap_or(Value::Null)
    }

    /// The wrapped cell.
    pub fn into_inner(self) -> C {
        self.inner
    }

    fn record<T: Serialize>(
        &mut self,
        call: CallKind,
        request: Value,
        result: Result<T, CellError>,
    ) -> Result<T, CellError> {
        let response = match &result {
            Ok(value) => json!({ "ok": serde_json::to_value(value).unwrap_or(Value::Null) }),
            Err(error) => json!({ "error": error.to_string() }),
        };
        self.records.push(Record {
            time_s: self.inner.now(),
            call,
            request,
            response,
        });
        result
    }
}

impl<C: Cell> Cell for Recorder<C> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn now(&self) -> f64 {
        self.inner.now()
    }

    fn prepare(&mut self, parts: &[PartGeometry]) -> Result<(), CellError> {
        self.inner.prepare(parts)
    }

    fn observe(
        &mut self,
        camera: &str,
        part: &PartGeometry,
        hint: Option<&Isometry3<f64>>,
    ) -> Result<Observation, CellError> {
        let result = self.inner.observe(camera, part, hint);
        self.record(
            CallKind::Observe,
            json!({ "camera": camera, "part": part.name, "hint": hint }),
            result,
        )
    }

    fn calibration_stations(&mut self, camera: &str, n: usize) -> Result<Vec<Station>, CellError> {
        let result = self.inner.calibration_stations(camera, n);
        self.record(
            CallKind::CalibrationStations,
            json!({ "camera": camera, "n": n }),
            result,
        )
    }

    fn move_to(&mut self, base_from_tool: &Isometry3<f64>, speed: f64) -> Result<(), CellError> {
        let result = self.inner.move_to(base_from_tool, speed);
        self.record(
            CallKind::MoveTo,
            json!({ "base_from_tool": base_from_tool, "speed": speed }),
            result,
        )
    }

    fn guarded_move(&mut self, motion: &GuardedMove) -> Result<GuardedOutcome, CellError> {
        let result = self.inner.guarded_move(motion);
        self.record(CallKind::GuardedMove, json!(motion), result)
    }

    fn follow_compliant(
        &mut self,
        path: &CompliantPath,
        stop: &StopCondition,
        cancel: &CancelToken,
    ) -> Result<PathOutcome, CellError> {
        let result = self.inner.follow_compliant(path, stop, cancel);
        self.record(
            CallKind::FollowCompliant,
            json!({ "path": path, "stop": stop }),
            result,
        )
    }

    fn wrench(&mut self) -> Result<Wrench, CellError> {
        let result = self.inner.wrench();
        self.record(CallKind::Wrench, Value::Null, result)
    }

    fn tool_pose(&mut self) -> Result<Isometry3<f64>, CellError> {
        let result = self.inner.tool_pose();
        self.record(CallKind::ToolPose, Value::Null, result)
    }

    fn open_gripper(&mut self, width: f64) -> Result<(), CellError> {
        let result = self.inner.open_gripper(width);
        self.record(CallKind::OpenGripper, json!({ "width": width }), result)
    }

    fn close_gripper(&mut self, speed: f64, force: f64) -> Result<GripOutcome, CellError> {
        let result = self.inner.close_gripper(speed, force);
        self.record(
            CallKind::CloseGripper,
            json!({ "speed": speed, "force": force }),
            result,
        )
    }

    fn deploy_probe(&mut self, deployed: bool) -> Result<(), CellError> {
        let result = self.inner.deploy_probe(deployed);
        self.record(
            CallKind::DeployProbe,
            json!({ "deployed": deployed }),
            result,
        )
    }

    fn truth(&self) -> Option<&dyn GroundTruth> {
        self.inner.truth()
    }
}
