//! Calibrated pinhole cameras with OpenCV's distortion model.

#[allow(clippy::module_inception)] // one main type per file, named after it
mod camera;

pub use camera::{Camera, CameraError};
