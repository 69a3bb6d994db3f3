//! The mass-spring simulator: springs, implicit Euler with a filtered PCG solve, constraints.

mod params;

pub use params::{SimParams, Substeps};
