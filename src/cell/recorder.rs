//! A decorator that records every call to a cell and its result, with the
//! cell time, as JSON: a real run can be replayed through the estimators
//! offline, and a test can check what the executor commanded.

use super::intercept::{Intercept, Intercepted, Reply};
use super::*;
use serde_json::{Value, json};

/// One call and its result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Record {
    /// Cell time when the call returned (s).
    pub time_s: f64,
    /// Which call.
    pub call: CallKind,
    /// The call with its arguments (`op` names it).
    pub request: Value,
    /// `{"ok": …}` or `{"error": …}`.
    pub response: Value,
}

/// The recording hook: every call, in order.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    records: Vec<Record>,
}

impl Intercept for Recording {
    fn after(&mut self, call: &Call<'_>, now: f64, reply: Reply<'_>) {
        let response = match reply {
            Ok(value) => json!({ "ok": value() }),
            Err(error) => json!({ "error": error.to_string() }),
        };
        self.records.push(Record {
            time_s: now,
            call: call.kind(),
            request: serde_json::to_value(call).unwrap_or(Value::Null),
            response,
        });
    }
}

/// A cell that records every call to the wrapped one.
pub type Recorder<C> = Intercepted<C, Recording>;

impl<C: Cell> Intercepted<C, Recording> {
    /// Wraps a cell.
    pub fn new(inner: C) -> Recorder<C> {
        Intercepted::with_hook(inner, Recording::default())
    }

    /// Every call so far, in order.
    pub fn records(&self) -> &[Record] {
        &self.hook().records
    }

    /// The calls as one JSON array.
    pub fn to_json(&self) -> Value {
        serde_json::to_value(self.records()).unwrap_or(Value::Null)
    }
}
