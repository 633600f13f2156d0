//! A decorator that fails calls instead of passing them to the cell: the
//! Nth call of a kind with a given error ([`fail`](Intercepted::fail)), or
//! every call with a probability, seeded, with an error of the kind such a
//! call meets on hardware ([`random`](Intercepted::random), what `run
//! --faults P` and `campaign --faults P` use). For testing that every step
//! stops safely on a fault.

use super::intercept::{Intercept, Intercepted};
use super::*;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::collections::HashMap;

/// The failing hook: which calls fail, and the calls of each kind so far.
#[derive(Debug, Default)]
pub struct Faults {
    faults: Vec<(CallKind, usize, CellError)>,
    counts: HashMap<CallKind, usize>,
    random: Option<(f64, StdRng)>,
    injected: usize,
}

/// The error a call of this kind meets when its device fails: a force spike
/// for a motion in contact, a protective stop for a free motion, a device
/// error for a camera, a gripper or a probe. The numbers say it was
/// injected.
pub fn fault_for(call: &Call<'_>) -> CellError {
    let device = |what: &str| CellError::Device {
        message: format!("injected fault: {what}"),
    };
    match call {
        Call::GuardedMove { motion } => CellError::ForceLimit {
            measured: match motion.stop {
                StopCondition::ForceAbove { newtons } => 2.0 * newtons,
                _ => 100.0,
            },
            limit: 0.0,
        },
        Call::FollowCompliant { path, .. } => CellError::ForceLimit {
            measured: 2.0 * path.press_force,
            limit: path.press_force,
        },
        Call::MoveTo { .. } => device("protective stop during a free motion"),
        Call::Observe { camera, .. } => device(&format!("camera `{camera}` gave no frame")),
        Call::CalibrationStations { .. } => device("a calibration station was unreachable"),
        Call::OpenGripper { .. } | Call::CloseGripper { .. } => {
            device("the gripper did not answer")
        }
        Call::DeployProbe { .. } => device("the probe did not report its position"),
        Call::ToolPose => device("the robot did not report its pose"),
        Call::Prepare { .. } => device("the controller did not answer"),
    }
}

impl Faults {
    /// How many calls this hook failed.
    pub fn injected(&self) -> usize {
        self.injected
    }
}

impl Intercept for Faults {
    fn before(&mut self, call: &Call<'_>) -> Result<(), CellError> {
        let kind = call.kind();
        let count = self.counts.entry(kind).or_insert(0);
        *count += 1;
        let chosen = self
            .faults
            .iter()
            .find(|(k, nth, _)| *k == kind && *nth == *count)
            .map(|(_, _, error)| error.clone());
        let drawn = match &mut self.random {
            Some((p, rng)) => (rng.random::<f64>() < *p).then(|| fault_for(call)),
            None => None,
        };
        match chosen.or(drawn) {
            Some(error) => {
                self.injected += 1;
                Err(error)
            }
            None => Ok(()),
        }
    }
}

/// A cell that fails the chosen calls of the wrapped one.
pub type FaultInjector<C> = Intercepted<C, Faults>;

impl<C: Cell> Intercepted<C, Faults> {
    /// Wraps a cell; no call fails until [`fail`](Self::fail) says so.
    pub fn new(inner: C) -> FaultInjector<C> {
        Intercepted::with_hook(inner, Faults::default())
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
        self.hook_mut().faults.push((kind, nth, error));
        self
    }

    /// Every call fails with probability `p`, drawn from `seed` (the same
    /// seed fails the same calls), with the error [`fault_for`] gives.
    ///
    /// ```
    /// use sigmatask::cell::Cell;
    /// use sigmatask::cell::faults::FaultInjector;
    /// use sigmatask::cell::scripted::ScriptedCell;
    /// let failures = |seed| {
    ///     let mut cell = FaultInjector::new(ScriptedCell::new()).random(0.3, seed);
    ///     (0..100).filter(|_| cell.open_gripper(0.05).is_err()).count()
    /// };
    /// assert_eq!(failures(1), failures(1));
    /// assert!((15..45).contains(&failures(1)));
    /// ```
    pub fn random(mut self, p: f64, seed: u64) -> FaultInjector<C> {
        self.hook_mut().random = Some((p, StdRng::seed_from_u64(seed ^ 0xfa17_fa17_fa17_fa17)));
        self
    }
}
