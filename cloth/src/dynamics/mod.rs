//! The mass-spring simulator: springs, implicit Euler with a filtered PCG solve, constraints,
//! attractors.

mod attractor;
mod error;
mod multigrid;
mod params;
mod simulator;
mod springs;
mod state;
mod system;

pub use attractor::{AttractionLaw, Attractor, AttractorTarget};
pub use error::{AttractorError, Divergence, SimError};
pub use params::{SimParams, Substeps};
pub use simulator::{SimCounters, Simulator};
pub use springs::SpringSet;
pub use state::ClothState;
