//! The mass-spring simulator: springs, implicit Euler with a filtered PCG solve, constraints,
//! attractors, self-collision.

mod attractor;
mod components;
mod error;
mod multigrid;
mod params;
mod self_collision;
mod simulator;
mod springs;
mod state;
mod stiffness;
mod surface_hit;
mod system;

pub use attractor::{AttractionLaw, Attractor, AttractorTarget};
pub use error::{AttractorError, Divergence, SimError};
pub use params::{SelfCollisionParams, SimParams, Substeps};
pub use simulator::{SimCounters, Simulator};
pub use springs::SpringSet;
pub use state::ClothState;
pub use surface_hit::SurfaceHit;
