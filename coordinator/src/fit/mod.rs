//! The two-layer fit: an outer pattern search over the free fabric parameters whose every
//! evaluation is an inner, frame-by-frame search over the driven points; and the simulated
//! annealing that finds the cloth's first pose.

mod fit_config;
mod inner_fit;
mod pose_estimate;
mod two_layer;

pub use fit_config::{FitConfig, InnerConfig};
pub use inner_fit::{fit_frames, InnerFit};
pub use pose_estimate::{estimate_pose, symmetric_poses, PoseEstimate, PoseSearchConfig};
pub use two_layer::{fit, FitError, FitOutcome};
