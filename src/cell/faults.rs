//! A decorator that fails chosen calls: the Nth call of a kind returns a
//! given error instead of reaching the cell. For testing that every step
//! stops safely on a fault.

use super::*;
use std::collections::HashMap;

/// Fails the chosen calls of the wrapped cell.
pub struct FaultInjector<C> {
    inner: C,
    faults: Vec<(CallKind, usize, CellError)>,
    counts: HashMap<CallKind, usize>,
}

impl<C: Cell> FaultInjector<C> {
    /// Wraps a cell; no call fails until [`fail`](Self::fail) says so.
    pub fn new(inner: C) -> FaultInjector<C> {
        FaultInjector {
            inner,
            faults: Vec::new(),
            counts: HashMap::new(),
        }
    }

    /// The `nth` call (1-based) of `kind` returns `error`.
    ///
    /// ```
    /// use sigmatask::cell::{CallKind, Cell, CellError};
    /// use sigmatask::cell::faults::FaultInjector;
    /// use sigmatask::cell::scripted::ScriptedCell;
    /// let error = CellError::Device { message: "gripper offline".into() };
    /// let mut cell = FaultInjector::new(ScriptedCell::new()).fail(CallKind::OpenGripper, 2, error.clone());
    /// assert!(cell.open_gripper(0.08).is_ok());
    /// assert_eq!(cell.open_gripper(0.08), Err(error));
    /// ```
    pub fn fail(mut self, kind: CallKind, nth: usize, error: CellError) -> FaultInjector<C> {
        self.faults.push((kind, nth, error));
        self
    }

    /// The wrapped cell.
    pub fn into_inner(self) -> C {
        self.inner
    }

    fn check(&mut self, kind: CallKind) -> Result<(), CellError> {
        let count = self.counts.entry(kind).or_insert(0);
        *count += 1;
        match self
            .faults
            .iter()
            .find(|(k, nth, _)| *k == kind && *nth == *count)
        {
            Some((_, _, error)) => Err(error.clone()),
            None => Ok(()),
        }
    }
}

impl<C: Cell> Cell for FaultInjector<C> {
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
        self.check(CallKind::Observe)?;
        self.inner.observe(camera, part, hint)
    }

    fn calibration_stations(&mut self, camera: &str, n: usize) -> Result<Vec<Station>, CellError> {
        self.check(CallKind::CalibrationStations)?;
        self.inner.calibration_stations(camera, n)
    }

    fn move_to(&mut self, base_from_tool: &Isometry3<f64>, speed: f64) -> Result<(), CellError> {
        self.check(CallKind::MoveTo)?;
        self.inner.move_to(base_from_tool, speed)
    }

    fn guarded_move(&mut self, motion: &GuardedMove) -> Result<GuardedOutcome, CellError> {
        self.check(CallKind::GuardedMove)?;
        self.inner.guarded_move(motion)
    }

    fn follow_compliant(
        &mut self,
        path: &CompliantPath,
        stop: &StopCondition,
        cancel: &CancelToken,
    ) -> Result<PathOutcome, CellError> {
        self.check(CallKind::FollowCompliant)?;
        self.inner.follow_compliant(path, stop, cancel)
    }

    fn wrench(&mut self) -> Result<Wrench, CellError> {
        self.check(CallKind::Wrench)?;
        self.inner.wrench()
    }

    fn tool_pose(&mut self) -> Result<Isometry3<f64>, CellError> {
        self.check(CallKind::ToolPose)?;
        self.inner.tool_pose()
    }

    fn open_gripper(&mut self, width: f64) -> Result<(), CellError> {
        self.check(CallKind::OpenGripper)?;
        self.inner.open_gripper(width)
    }

    fn close_gripper(&mut self, speed: f64, force: f64) -> Result<GripOutcome, CellError> {
        self.check(CallKind::CloseGripper)?;
        self.inner.close_gripper(speed, force)
    }

    fn deploy_probe(&mut self, deployed: bool) -> Result<(), CellError> {
        self.check(CallKind::DeployProbe)?;
        self.inner.deploy_probe(deployed)
    }

    fn truth(&self) -> Option<&dyn GroundTruth> {
        self.inner.truth()
    }
}
