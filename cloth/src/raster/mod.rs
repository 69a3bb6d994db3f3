//! Silhouettes: bit-packed masks, triangle rasterisation, XOR and IoU against observations; and
//! textured colour frames of the same coverage, for feature trackers.

mod bitmask;
mod dot_texture;
mod error;
mod observed_mask;
mod pixel_box;
mod print;
mod rasterize;
mod score;
mod silhouette_renderer;
mod surface;
mod textured_renderer;

pub use bitmask::BitMask;
pub use dot_texture::{DotTexture, DotTextureParams};
pub use error::RasterError;
pub use observed_mask::ObservedMask;
pub use pixel_box::PixelBox;
pub use print::{PrintMap, PrintRenderer, PRINT_MAP_SIZE};
pub use rasterize::{rasterize_triangle, rasterize_triangles, EDGE_TOLERANCE, MAX_COORDINATE};
pub use score::MaskScore;
pub use silhouette_renderer::SilhouetteRenderer;
pub use textured_renderer::{TexturedParams, TexturedRenderer};
