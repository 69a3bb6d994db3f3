//! The mass-spring simulator: springs, implicit Euler with a filtered PCG solve, constraints.

mod error;
mod multigrid;
mod params;
mod simulator;
mod springs;
mod state;
mod system;

pub use error::{Divergence, SimError};
pub use params::{SimParams, Substeps};
pub use simulator::{SimCounters, Simulator};
pub use springs::SpringSet;
pub use state::ClothState;
