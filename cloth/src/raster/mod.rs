//! Silhouettes: bit-packed masks, triangle rasterisation, XOR and IoU against observations.

mod bitmask;
mod pixel_box;
mod rasterize;

pub use bitmask::BitMask;
pub use pixel_box::PixelBox;
pub use rasterize::{rasterize_triangle, rasterize_triangles, MAX_COORDINATE};
