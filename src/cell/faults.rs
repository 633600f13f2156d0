//! A decorator that fails chosen calls: the Nth call of a kind returns a
//! given error instead of reaching the cell. For testing that every step
//! stops safely on a fault.

use super::intercept::{Intercept, Intercepted};
use super::*;
use std::collections::HashMap;

/// The failing hook: which calls fail, and the calls of each kind so far.
#[derive(Debug, Clone, Default)]
pub struct Faults {
    faults: Vec<(CallKind, usize, CellError)>,
    counts: HashMap<CallKind, usize>,
}

impl Intercept for Faults {
    fn before(&mut self, call: &Call<'_>) -> Result<(), CellError> {
        let kind = call.kind();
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
}
