//! `clothfit-tracking`: the OpenCV shell around the core. It reads what cameras recorded
//! (colour frames, calibration files) and turns it into data the core understands:
//! silhouettes, camera parameters and [`Tracks`](clothfit_cloth::tracks::Tracks).
//! Nothing downstream of it links OpenCV: workers receive tracks as data.

mod calibration;
mod error;
mod rays;
mod recording;
mod scene_calibration;

pub use calibration::{read_calibration, write_calibration, Calibration};
pub use error::TrackingError;
pub use rays::{closest_midpoint, pixel_rays, triangulate, Ray};
pub use recording::{
    bgr_from_rgb, read_video, video_path, write_video, Recording, VIDEO_EXTENSIONS,
};
pub use scene_calibration::inline_calibrations;
mod image_io;
mod silhouette;

pub use image_io::{mask_to_mat, mat_to_mask, read_colour, read_grey};
pub use silhouette::{extract_print, extract_silhouette, ColourKey};
mod features;
mod footage;
mod track;

pub use footage::{CameraFootage, Footage};
pub use track::{track, Method, Seen, TrackRun, TrackerParams};
mod truth;

pub use truth::{frame_quality, FrameQuality, TruthMeshes, OUTLIER_MM, OUTLIER_PX};
