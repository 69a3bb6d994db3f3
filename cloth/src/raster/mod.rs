//! Silhouettes: bit-packed masks, triangle rasterisation, XOR and IoU against observations.

mod bitmask;

pub use bitmask::BitMask;
