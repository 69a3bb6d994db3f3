//! Calibrated pinhole cameras with OpenCV's distortion model.

mod camera;

pub use camera::{Camera, CameraError};
