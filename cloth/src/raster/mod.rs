//! Silhouettes: bit-packed masks, triangle rasterisation, XOR and IoU against observations.

mod bitmask;
mod error;
mod observed_mask;
mod pixel_box;
mod rasterize;
mod score;
mod silhouette_renderer;

pub use bitmask::BitMask;
pub use error::RasterError;
pub use observed_mask::ObservedMask;
pub use pixel_box::PixelBox;
pub use rasterize::{rasterize_triangle, rasterize_triangles, EDGE_TOLERANCE, MAX_COORDINATE};
pub use score::MaskScore;
pub use silhouette_renderer::SilhouetteRenderer;
