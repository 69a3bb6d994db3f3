//! The two-layer fit: an outer pattern search over the free fabric parameters whose every
//! evaluation is an inner, frame-by-frame search over the driven points; and the simulated
//! annealing that finds the cloth's first pose.

mod fit_config;
mod frame_step;
mod inner_fit;
mod pose_estimate;
mod step_memo;
mod trial;
mod two_layer;

pub use fit_config::{Continuation, FitConfig, InnerConfig};
pub use frame_step::{
    run_step, FrameStep, FrameStepper, LocalSteps, PooledSteps, StartState, StepEvaluator,
    StepValue,
};
pub use inner_fit::{fit_frames, fit_frames_memoised, fit_frames_with, replay, InnerFit};
pub use pose_estimate::{estimate_pose, symmetric_poses, PoseEstimate, PoseSearchConfig};
pub use step_memo::StepMemo;
pub use trial::{simulated_scene, Chains, Guide, LocalTrials, Trial, TrialOutcome, TrialRunner};
pub use two_layer::{fabric_at, fit, fit_local, FitError, FitOutcome};

/// A small rendered lift-corner scene (4×4 particles, 64×48 images) for the fit's unit tests.
#[cfg(test)]
pub(crate) fn small_lift_corner(frames: u32) -> clothfit_cloth::scene::SceneData {
    use clothfit_cloth::model::Pose;
    use clothfit_cloth::synth::{lift_corner, LiftCornerParams};
    let params = LiftCornerParams {
        resolution: 4,
        frames,
        image_size: (64, 48),
        ..Default::default()
    };
    let (data, _) = lift_corner(&params)
        .unwrap()
        .render(&Pose::default())
        .unwrap();
    data
}
