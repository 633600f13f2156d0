//! One forwarding mechanism for every decorator of a cell: an
//! [`Intercept`] sees each [`Call`] before it reaches the wrapped cell (and
//! may answer it with an error instead) and after (with the reply), and
//! [`Intercepted`] forwards every method of [`Cell`] through it. The
//! recorder and the fault injector are two hooks on it, not two
//! hand-written forwarding impls.

use super::*;
use serde_json::Value;

/// A reply as the hook sees it: the value as JSON on demand, or the error.
pub type Reply<'a> = Result<&'a dyn Fn() -> Value, &'a CellError>;

/// What a decorator does around each call.
pub trait Intercept {
    /// Before the call reaches the cell: an `Err` answers the call instead,
    /// and the cell never sees it.
    fn before(&mut self, _call: &Call<'_>) -> Result<(), CellError> {
        Ok(())
    }

    /// After the call, with the cell time it returned at and its reply
    /// (also when `before` answered it).
    fn after(&mut self, _call: &Call<'_>, _now: f64, _reply: Reply<'_>) {}
}

/// A cell wrapped with a hook.
pub struct Intercepted<C, I> {
    inner: C,
    hook: I,
}

impl<C: Cell, I: Intercept> Intercepted<C, I> {
    /// Wraps `inner` with `hook`.
    pub fn with_hook(inner: C, hook: I) -> Intercepted<C, I> {
        Intercepted { inner, hook }
    }

    /// The hook.
    pub fn hook(&self) -> &I {
        &self.hook
    }

    /// The hook, to change it.
    pub fn hook_mut(&mut self) -> &mut I {
        &mut self.hook
    }

    /// The wrapped cell.
    pub fn inner(&self) -> &C {
        &self.inner
    }

    /// The wrapped cell, unwrapped.
    pub fn into_inner(self) -> C {
        self.inner
    }

    fn pass<T: Serialize>(
        &mut self,
        call: Call<'_>,
        body: impl FnOnce(&mut C) -> Result<T, CellError>,
    ) -> Result<T, CellError> {
        let result = self.hook.before(&call).and_then(|()| body(&mut self.inner));
        let now = self.inner.now();
        match &result {
            Ok(value) => {
                let json = || serde_json::to_value(value).unwrap_or(Value::Null);
                self.hook.after(&call, now, Ok(&json));
            }
            Err(error) => self.hook.after(&call, now, Err(error)),
        }
        result
    }
}

impl<C: Cell, I: Intercept> Cell for Intercepted<C, I> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn now(&self) -> f64 {
        self.inner.now()
    }

    fn prepare(&mut self, parts: &[PartGeometry]) -> Result<(), CellError> {
        self.pass(Call::Prepare { parts }, |c| c.prepare(parts))
    }

    fn observe(
        &mut self,
        camera: &str,
        part: &PartGeometry,
        hint: Option<&Isometry3<f64>>,
    ) -> Result<Observation, CellError> {
        self.pass(Call::Observe { camera, part, hint }, |c| {
            c.observe(camera, part, hint)
        })
    }

    fn calibration_stations(&mut self, camera: &str, n: usize) -> Result<Vec<Station>, CellError> {
        self.pass(Call::CalibrationStations { camera, n }, |c| {
            c.calibration_stations(camera, n)
        })
    }

    fn move_to(
        &mut self,
        base_from_tool: &Isometry3<f64>,
        speed: f64,
        cancel: &CancelToken,
    ) -> Result<(), CellError> {
        self.pass(
            Call::MoveTo {
                base_from_tool,
                speed,
            },
            |c| c.move_to(base_from_tool, speed, cancel),
        )
    }

    fn guarded_move(
        &mut self,
        motion: &GuardedMove,
        cancel: &CancelToken,
    ) -> Result<GuardedOutcome, CellError> {
        self.pass(Call::GuardedMove { motion }, |c| {
            c.guarded_move(motion, cancel)
        })
    }

    fn follow_compliant(
        &mut self,
        path: &CompliantPath,
        stop: &StopCondition,
        cancel: &CancelToken,
    ) -> Result<PathOutcome, CellError> {
        self.pass(Call::FollowCompliant { path, stop }, |c| {
            c.follow_compliant(path, stop, cancel)
        })
    }

    fn tool_pose(&mut self) -> Result<Isometry3<f64>, CellError> {
        self.pass(Call::ToolPose, |c| c.tool_pose())
    }

    fn open_gripper(&mut self, width: f64) -> Result<(), CellError> {
        self.pass(Call::OpenGripper { width }, |c| c.open_gripper(width))
    }

    fn close_gripper(&mut self, speed: f64, force: f64) -> Result<GripOutcome, CellError> {
        self.pass(Call::CloseGripper { speed, force }, |c| {
            c.close_gripper(speed, force)
        })
    }

    fn deploy_probe(&mut self, deployed: bool) -> Result<(), CellError> {
        self.pass(Call::DeployProbe { deployed }, |c| c.deploy_probe(deployed))
    }

    fn truth(&self) -> Option<&dyn GroundTruth> {
        self.inner.truth()
    }

    fn extremes(&self) -> Option<Extremes> {
        self.inner.extremes()
    }
}
