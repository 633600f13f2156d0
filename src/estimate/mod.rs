//! Estimators: the models that turn a cell's measurements into belief
//! updates. Each knows the belief math and the parts' geometry, never the
//! language, the executor or a cell (`tests/architecture.rs`).
//!
//! - [`grasp`]: the quasi-static squeeze of a box between two parallel jaws
//!   and the particle filter weighted by the measured finger width.
//! - [`camera`]: a part's pose from a point cloud (point-to-plane
//!   registration of its box) with Monte Carlo uncertainty.
//! - [`touch`]: a part's pose from probe contacts (proximity model,
//!   Scaling Series) and the planning of the touches.
//! - [`handeye`]: `A X = X B` for a fixed camera, with the covariance of `X`.
//! - [`surface`]: a part resting on a known plane (the table, a face).

pub mod camera;
pub mod grasp;
pub mod handeye;
pub mod surface;
pub mod touch;
