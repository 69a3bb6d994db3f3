//! Geometry on the cloth's triangle mesh: bounding boxes, a bounding-volume hierarchy over the
//! triangles, ray casts and closest points.

mod aabb;
mod bvh;
mod triangle;

pub use aabb::Aabb;
pub use bvh::{Bvh, RayHit, VertexTrianglePair};
pub use triangle::{closest_point_weights, ray_triangle};
