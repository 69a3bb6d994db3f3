//! A camera's recording: an image sequence (`images/<camera>/<frame:06>.png`) or a video file
//! (`<camera>.mp4`, `.avi` or `.mkv` beside scene.toml), read frame by frame.

use std::path::{Path, PathBuf};

use clothfit_cloth::io::image_path;
use opencv::core::{Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture, VideoWriter};

use crate::error::{cv_path, CvContext, TrackingError};
use crate::image_io::{read_colour, read_grey};

/// Video containers looked for, in this order, when a camera has no image sequence.
pub const VIDEO_EXTENSIONS: [&str; 3] = ["mp4", "avi", "mkv"];

/// One camera's frames `0..frames`.
pub struct Recording {
    source: Source,
    frames: u32,
    /// A video's frames, decoded on first use (videos are read front to back).
    decoded: Vec<Mat>,
}

enum Source {
    Images { dir: PathBuf, camera: String },
    Video(PathBuf),
}

impl Recording {
    /// Camera `camera`'s recording in scene directory `dir`: its image sequence when frame 0's
    /// image exists, else its video file.
    pub fn open(dir: &Path, camera: &str, frames: u32) -> Result<Recording, TrackingError> {
        let source = if image_path(dir, camera, 0).is_file() {
            Source::Images {
                dir: dir.to_owned(),
                camera: camera.to_owned(),
            }
        } else if let Some(video) = video_path(dir, camera) {
            Source::Video(video)
        } else {
            return Err(TrackingError::Image {
                path: image_path(dir, camera, 0),
                reason: format!(
                    "no such file, and no video {camera}.{{{}}} beside scene.toml",
                    VIDEO_EXTENSIONS.join(",")
                ),
            });
        };
        Ok(Recording {
            source,
            frames,
            decoded: Vec::new(),
        })
    }

    /// Frame `frame` in colour (8-bit BGR).
    pub fn colour(&mut self, frame: u32) -> Result<Mat, TrackingError> {
        match &self.source {
            Source::Images { dir, camera } => read_colour(&image_path(dir, camera, frame)),
            Source::Video(path) => {
                if self.decoded.is_empty() {
                    self.decoded = read_video(path, self.frames)?;
                }
                Ok(self.decoded[frame as usize].clone())
            }
        }
    }

    /// Frame `frame` in grey.
    pub fn grey(&mut self, frame: u32) -> Result<Mat, TrackingError> {
        if let Source::Images { dir, camera } = &self.source {
            return read_grey(&image_path(dir, camera, frame));
        }
        let colour = self.colour(frame)?;
        let mut grey = Mat::default();
        imgproc::cvt_color_def(&colour, &mut grey, imgproc::COLOR_BGR2GRAY)
            .context(|| "converting a video frame to grey".into())?;
        Ok(grey)
    }
}

/// Camera `camera`'s video file in `dir`, if it has one.
pub fn video_path(dir: &Path, camera: &str) -> Option<PathBuf> {
    VIDEO_EXTENSIONS
        .iter()
        .map(|ext| dir.join(format!("{camera}.{ext}")))
        .find(|p| p.is_file())
}

/// The first `frames` frames of a video, in colour.
pub fn read_video(path: &Path, frames: u32) -> Result<Vec<Mat>, TrackingError> {
    let bad = |reason: String| TrackingError::Image {
        path: path.to_owned(),
        reason,
    };
    let name = cv_path(path)?;
    let mut capture = VideoCapture::from_file(name, videoio::CAP_ANY)
        .context(|| format!("{}: opening the video", path.display()))?;
    if !capture.is_opened().unwrap_or(false) {
        return Err(bad("OpenCV cannot open it as a video".into()));
    }
    let mut out = Vec::with_capacity(frames as usize);
    for f in 0..frames {
        let mut frame = Mat::default();
        let read = capture
            .read(&mut frame)
            .context(|| format!("{}: decoding frame {f}", path.display()))?;
        if !read || frame.empty() {
            return Err(bad(format!("has {f} frames; the scene needs {frames}")));
        }
        out.push(frame);
    }
    Ok(out)
}

/// Writes BGR `frames` as a lossless video (FFV1) at `fps`, for synthetic scenes.
pub fn write_video(path: &Path, frames: &[Mat], fps: f64) -> Result<(), TrackingError> {
    let bad = |reason: String| TrackingError::Image {
        path: path.to_owned(),
        reason,
    };
    let name = cv_path(path)?;
    let Some(first) = frames.first() else {
        return Err(bad("no frames to write".into()));
    };
    let size = Size::new(first.cols(), first.rows());
    let fourcc = VideoWriter::fourcc('F', 'F', 'V', '1').context(|| "FFV1 fourcc".into())?;
    let mut writer = VideoWriter::new(name, fourcc, fps, size, true)
        .context(|| format!("{}: opening the video for writing", path.display()))?;
    if !writer.is_opened().unwrap_or(false) {
        return Err(bad("OpenCV cannot write an FFV1 video here".into()));
    }
    for frame in frames {
        writer
            .write(frame)
            .context(|| format!("{}: writing a frame", path.display()))?;
    }
    writer
        .release()
        .context(|| format!("{}: finishing the video", path.display()))
}

/// An 8-bit RGB buffer (`width × height × 3`, row-major) as a BGR Mat.
pub fn bgr_from_rgb(width: u32, height: u32, rgb: &[u8]) -> Result<Mat, TrackingError> {
    let ctx = || "converting an RGB frame".to_string();
    let flat = Mat::from_slice(rgb).context(ctx)?;
    let shaped = flat.reshape(3, height as i32).context(ctx)?;
    let mut bgr = Mat::default();
    imgproc::cvt_color_def(&shaped, &mut bgr, imgproc::COLOR_RGB2BGR).context(ctx)?;
    debug_assert_eq!(bgr.cols() as u32, width);
    Ok(bgr)
}
