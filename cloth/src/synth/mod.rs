//! Synthetic scenes with ground truth, for demos, tests and benchmarks.

mod lift_corner;

pub use lift_corner::{lift_corner, LiftCornerParams, SynthScene};
