//! Planning: pure functions from beliefs and geometry to what a step
//! commands, unit-tested here against Monte Carlo and hand computations.
//!
//! Consumes beliefs' draws and moments (`belief/`), part and feature
//! geometry and search patterns (`search/`); produces plans and the
//! trace's records of them (`record`). Knows nothing of cells, the
//! executor, the language or any physics engine: the executor (`exec/`)
//! runs what these plan.

pub mod grasp;
pub mod insert;
