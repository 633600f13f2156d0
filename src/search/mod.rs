//! Search patterns fitted to the belief.
//!
//! Consumes planar beliefs (a mean and a 2×2 covariance, or samples) of
//! where a hole lies relative to its pin; produces search regions
//! ([`Ellipse`], fitted with clarabel for sampled beliefs), search paths
//! ([`pattern::Pattern`], or [`Pecks`] for a target a sliding press would
//! drag) and their analysis (expected search length, mass covered, largest
//! gap, the lower bound). Uses nalgebra and clarabel; knows
//! nothing of the language, the executor or any cell.

pub mod pattern;
pub mod peck;
pub mod region;
pub mod relative;

pub use pattern::{Coverage, Pattern, PatternKind};
pub use peck::Pecks;
pub use region::{Ellipse, RegionError};
