//! Calibrated pinhole cameras with OpenCV's distortion model.

// The file is named after its main type, as elsewhere in the crate.
#[allow(clippy::module_inception)]
mod camera;

pub use camera::{Camera, CameraError};
