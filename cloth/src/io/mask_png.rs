use std::path::Path;

use image::{DynamicImage, GrayImage, ImageFormat, Luma};

use crate::raster::BitMask;
use crate::scene::SceneError;

use super::create_parent;

/// Writes a mask as an 8-bit grey PNG (cloth 255, background 0), creating parent directories.
pub fn write_mask_png(path: &Path, mask: &BitMask) -> Result<(), SceneError> {
    let img = GrayImage::from_fn(mask.width(), mask.height(), |x, y| {
        Luma([if mask.get(x, y) { 255 } else { 0 }])
    });
    create_parent(path)?;
    img.save_with_format(path, ImageFormat::Png)
        .map_err(|source| SceneError::Encode {
            path: path.to_path_buf(),
            source,
        })
}

/// Reads a silhouette PNG: a pixel is cloth when any colour channel exceeds 127 (alpha is not
/// a colour).
pub fn read_mask_png(path: &Path) -> Result<BitMask, SceneError> {
    decode_mask(path).map_err(|e| match e {
        MaskReadError::Io(source) => SceneError::Read {
            path: path.to_path_buf(),
            source,
        },
        MaskReadError::Decode(source) => SceneError::Decode {
            path: path.to_path_buf(),
            source,
        },
    })
}

/// Why a mask did not load, before the caller adds which camera and frame it was for.
pub(crate) enum MaskReadError {
    Io(std::io::Error),
    Decode(image::ImageError),
}

pub(crate) fn decode_mask(path: &Path) -> Result<BitMask, MaskReadError> {
    decode_mask_bytes(&std::fs::read(path).map_err(MaskReadError::Io)?)
}

pub(crate) fn decode_mask_bytes(bytes: &[u8]) -> Result<BitMask, MaskReadError> {
    let img = image::load_from_memory_with_format(bytes, ImageFormat::Png)
        .map_err(MaskReadError::Decode)?;
    Ok(to_mask(&img))
}

fn to_mask(img: &DynamicImage) -> BitMask {
    match img {
        DynamicImage::ImageLuma8(g) => {
            BitMask::from_fn(g.width(), g.height(), |x, y| g.get_pixel(x, y)[0] > 127)
        }
        other => {
            // 8-bit RGB(A), grey+alpha, and 16-bit images: one conversion keeps this short; 16-bit
            // values scale to 8 bits, so the threshold means the same.
            let rgb = other.to_rgb8();
            BitMask::from_fn(rgb.width(), rgb.height(), |x, y| {
                rgb.get_pixel(x, y).0.iter().any(|&c| c > 127)
            })
        }
    }
}
