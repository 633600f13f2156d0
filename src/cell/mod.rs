//! Cells: what a task runs in. This module will hold the Cell trait (the
//! hardware abstraction, speaking measurements and poses, never beliefs);
//! for now it holds the cell description files, which the checker reads for
//! the facts it proves against (cameras, gripper opening).

pub mod description;

pub use description::{CellDescription, DescriptionError};
