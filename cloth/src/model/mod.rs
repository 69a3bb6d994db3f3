//! The cloth model: fabric parameters, the particle grid and its springs.

mod fabric;
mod grid;

pub use fabric::{Fabric, FabricParam};
pub use grid::{ClothGrid, Pose};
