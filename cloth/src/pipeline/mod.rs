//! Runs a scene: its cloth forward through the frames, and the silhouettes scored per camera.

mod attraction;
mod forward;
mod frame_evaluator;
mod print_scorer;
mod scorer;
mod silhouette_pull;

pub use attraction::Attraction;
pub use forward::{
    render_masks, simulate_frames, simulate_observed_frames, ForwardRun, TRACK_REACH,
};
pub use frame_evaluator::{EvaluationError, FrameEvaluator};
pub use scorer::{fit_error, CameraFrameScore, FrameScorer, Observations};
