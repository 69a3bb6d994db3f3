//! Frames in and out of OpenCV.

use std::path::Path;

use clothfit_cloth::raster::BitMask;
use opencv::core::{Mat, CV_8UC1};
use opencv::imgcodecs;
use opencv::prelude::*;

use crate::error::{cv_path, CvContext, TrackingError};

/// A colour frame (8-bit BGR, as OpenCV loads it).
pub fn read_colour(path: &Path) -> Result<Mat, TrackingError> {
    read(path, imgcodecs::IMREAD_COLOR)
}

/// A frame as 8-bit grey, for feature detection and optical flow.
pub fn read_grey(path: &Path) -> Result<Mat, TrackingError> {
    read(path, imgcodecs::IMREAD_GRAYSCALE)
}

fn read(path: &Path, flags: i32) -> Result<Mat, TrackingError> {
    let image = |reason: String| TrackingError::Image {
        path: path.to_owned(),
        reason,
    };
    let name = cv_path(path)?;
    if !path.is_file() {
        return Err(image("no such file".into()));
    }
    let mat = imgcodecs::imread(name, flags).context(|| format!("{}: reading", path.display()))?;
    if mat.empty() {
        return Err(image("not an image OpenCV can decode".into()));
    }
    Ok(mat)
}

/// An 8-bit single-channel Mat (non-zero = set) as a bit mask.
pub fn mat_to_mask(mat: &Mat) -> Result<BitMask, TrackingError> {
    let ctx = || "reading a mask".to_string();
    let (w, h) = (mat.cols() as u32, mat.rows() as u32);
    let mut mask = BitMask::new(w, h);
    for y in 0..h {
        let row = mat.at_row::<u8>(y as i32).context(ctx)?;
        for (x, &v) in row.iter().enumerate() {
            if v != 0 {
                mask.set(x as u32, y, true);
            }
        }
    }
    Ok(mask)
}

/// A bit mask as an 8-bit single-channel Mat (255 = set), e.g. to restrict feature detection.
pub fn mask_to_mat(mask: &BitMask) -> Result<Mat, TrackingError> {
    let ctx = || "building a mask image".to_string();
    let mut mat = Mat::new_rows_cols_with_default(
        mask.height() as i32,
        mask.width() as i32,
        CV_8UC1,
        0.into(),
    )
    .context(ctx)?;
    for y in 0..mask.height() {
        let row = mat.at_row_mut::<u8>(y as i32).context(ctx)?;
        for (x, v) in row.iter_mut().enumerate() {
            if mask.get(x as u32, y) {
                *v = 255;
            }
        }
    }
    Ok(mat)
}
