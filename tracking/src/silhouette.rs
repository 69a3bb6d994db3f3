//! Silhouettes from colour frames, for scenes recorded without masks: a colour key against a
//! plain background, cleaned up morphologically.

use clothfit_cloth::raster::BitMask;
use opencv::core::{self, Mat, Point, Scalar, Size, Vector};
use opencv::imgproc;
use opencv::prelude::*;

use crate::error::{CvContext, TrackingError};
use crate::image_io::mat_to_mask;

/// How cloth is told from background.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColourKey {
    /// The background colour (B, G, R); `None` takes the median colour of the frame's border,
    /// which a plain background fills.
    pub background: Option<[u8; 3]>,
    /// A pixel whose colour differs from the background by more than this in any channel is
    /// cloth. Default 20 levels: above sensor noise, below the print's contrast.
    pub threshold: u8,
    /// A pixel whose hue differs from the background's by more than this (sum of the changes
    /// of R − G and B − G) is cloth, however dark its shading. Default 6 levels.
    pub chroma_threshold: u8,
    /// Blobs smaller than this many pixels (specks, reflections) are dropped. Default 50.
    pub min_area: f64,
}

impl Default for ColourKey {
    fn default() -> Self {
        ColourKey {
            background: None,
            threshold: 20,
            chroma_threshold: 6,
            min_area: 50.0,
        }
    }
}

/// The cloth's silhouette in a BGR frame (8-bit, continuous): pixels off the background colour
/// or hue, opened to drop
/// specks, closed to bridge print that matches the background, and filled (a sheet's silhouette
/// has no holes where the background shows through only rarely; a fold that opens one is lost).
pub fn extract_silhouette(frame: &Mat, key: &ColourKey) -> Result<BitMask, TrackingError> {
    let ctx = || "extracting a silhouette".to_string();
    if frame.typ() != core::CV_8UC3 || !frame.is_continuous() {
        return Err(TrackingError::OpenCv {
            context: ctx(),
            source: opencv::Error::new(
                core::StsUnsupportedFormat,
                "expected a continuous 8-bit BGR frame",
            ),
        });
    }
    let background = match key.background {
        Some(bgr) => bgr,
        None => border_median(frame)?,
    };
    let mut raw =
        Mat::new_rows_cols_with_default(frame.rows(), frame.cols(), core::CV_8UC1, 0.into())
            .context(ctx)?;
    let bgr = frame.data_bytes().context(ctx)?;
    let out = raw.data_bytes_mut().context(ctx)?;
    let bg = background.map(i32::from);
    let (threshold, chroma_threshold) = (i32::from(key.threshold), i32::from(key.chroma_threshold));
    for (o, px) in out.iter_mut().zip(bgr.chunks_exact(3)) {
        let [b, g, r] = [px[0], px[1], px[2]].map(i32::from);
        let brightness = (b - bg[0])
            .abs()
            .max((g - bg[1]).abs())
            .max((r - bg[2]).abs());
        // Hue against the background's, which shading and grey noise leave alone.
        let chroma = ((r - g) - (bg[2] - bg[1])).abs() + ((b - g) - (bg[0] - bg[1])).abs();
        if brightness > threshold || chroma > chroma_threshold {
            *o = 255;
        }
    }
    let kernel = imgproc::get_structuring_element(
        imgproc::MORPH_ELLIPSE,
        Size::new(3, 3),
        Point::new(-1, -1),
    )
    .context(ctx)?;
    let border = imgproc::morphology_default_border_value().context(ctx)?;
    let morph = |src: &Mat, op: i32| -> Result<Mat, TrackingError> {
        let mut dst = Mat::default();
        imgproc::morphology_ex(
            src,
            &mut dst,
            op,
            &kernel,
            Point::new(-1, -1),
            1,
            core::BORDER_CONSTANT,
            border,
        )
        .context(ctx)?;
        Ok(dst)
    };
    let cleaned = morph(&morph(&raw, imgproc::MORPH_OPEN)?, imgproc::MORPH_CLOSE)?;
    let mut contours: Vector<Vector<Point>> = Vector::new();
    imgproc::find_contours(
        &cleaned,
        &mut contours,
        imgproc::RETR_EXTERNAL,
        imgproc::CHAIN_APPROX_SIMPLE,
        Point::new(0, 0),
    )
    .context(ctx)?;
    let kept: Vector<Vector<Point>> = contours
        .iter()
        .filter(|c| imgproc::contour_area(c, false).unwrap_or(0.0) >= key.min_area)
        .collect();
    let mut filled = Mat::zeros(frame.rows(), frame.cols(), core::CV_8UC1)
        .context(ctx)?
        .to_mat()
        .context(ctx)?;
    imgproc::draw_contours(
        &mut filled,
        &kept,
        -1,
        Scalar::all(255.0),
        imgproc::FILLED,
        imgproc::LINE_8,
        &core::no_array(),
        i32::MAX,
        Point::new(0, 0),
    )
    .context(ctx)?;
    mat_to_mask(&filled)
}

/// The per-channel median of the frame's one-pixel border.
fn border_median(frame: &Mat) -> Result<[u8; 3], TrackingError> {
    let ctx = || "sampling the background".to_string();
    let (w, h) = (frame.cols(), frame.rows());
    let mut samples: [Vec<u8>; 3] = Default::default();
    let mut take = |x: i32, y: i32| -> Result<(), TrackingError> {
        let px = frame.at_2d::<core::Vec3b>(y, x).context(ctx)?;
        for (s, v) in samples.iter_mut().zip(px.0) {
            s.push(v);
        }
        Ok(())
    };
    for x in 0..w {
        take(x, 0)?;
        take(x, h - 1)?;
    }
    for y in 1..h - 1 {
        take(0, y)?;
        take(w - 1, y)?;
    }
    Ok(samples.map(|mut s| {
        s.sort_unstable();
        s[s.len() / 2]
    }))
}

/// Where a BGR frame (8-bit, continuous) shows the cloth's print: pixels of `silhouette` whose
/// colour is saturated, `(max − min) / max > saturation` over the channels. Saturation ignores
/// shading, which scales the channels alike, so a dot in a fold's shadow still counts, and a
/// plain base (off-white, say) does not.
pub fn extract_print(
    frame: &Mat,
    silhouette: &BitMask,
    saturation: f64,
) -> Result<BitMask, TrackingError> {
    let ctx = || "extracting a print".to_string();
    let (cols, rows) = (frame.cols().max(0) as u32, frame.rows().max(0) as u32);
    if frame.typ() != core::CV_8UC3
        || !frame.is_continuous()
        || (cols, rows) != (silhouette.width(), silhouette.height())
    {
        return Err(TrackingError::OpenCv {
            context: ctx(),
            source: opencv::Error::new(
                core::StsUnsupportedFormat,
                "expected a continuous 8-bit BGR frame of the silhouette's size",
            ),
        });
    }
    let bgr = frame.data_bytes().context(ctx)?;
    Ok(BitMask::from_fn(cols, rows, |x, y| {
        let k = 3 * (y as usize * cols as usize + x as usize);
        let px = &bgr[k..k + 3];
        let (high, low) = (
            f64::from(px[0].max(px[1]).max(px[2])),
            f64::from(px[0].min(px[1]).min(px[2])),
        );
        silhouette.get(x, y) && high > 0.0 && high - low > saturation * high
    }))
}
