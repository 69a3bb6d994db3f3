//! `clothfit-cloth`: the pure core of clothfit.
//!
//! - [`model`]: fabric parameters ([`model::Fabric`]) and the particle grid ([`model::ClothGrid`]).
//! - [`dynamics`]: the implicit mass-spring simulator and its attractors ([`dynamics::Attractor`]).
//! - [`geometry`]: bounding boxes and a BVH over the mesh triangles (ray casts, proximity).
//! - [`camera`]: calibrated OpenCV pinhole cameras.
//! - [`raster`]: bit-packed silhouettes, rasterisation, XOR/IoU scores.
//! - [`scene`]: the validated scene description and its typed errors.
//! - [`io`]: the only module that touches the filesystem (scene directories, PNG, OBJ).
//!
//! Everything here is deterministic and synchronous.

pub mod camera;
pub mod dynamics;
pub mod geometry;
pub mod io;
pub mod math;
pub mod model;
pub mod pipeline;
pub mod raster;
pub mod scene;
pub mod synth;
pub mod tracks;
