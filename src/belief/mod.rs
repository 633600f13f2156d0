//! Belief math (in progress).
