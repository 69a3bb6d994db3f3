use std::path::Path;

use image::{ImageFormat, RgbImage};

use crate::scene::SceneError;

use super::create_parent;

/// Writes a colour frame as an 8-bit RGB PNG, creating parent directories.
pub fn write_colour_png(path: &Path, image: &RgbImage) -> Result<(), SceneError> {
    create_parent(path)?;
    image
        .save_with_format(path, ImageFormat::Png)
        .map_err(|source| SceneError::Encode {
            path: path.to_path_buf(),
            source,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_reads_back_as_written() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("images/cam0/000000.png");
        let image = RgbImage::from_fn(7, 5, |x, y| image::Rgb([x as u8 * 30, y as u8 * 40, 200]));
        write_colour_png(&path, &image).expect("written");
        let back = image::open(&path).expect("decodes").to_rgb8();
        assert_eq!(back, image);
    }
}
