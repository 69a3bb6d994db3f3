//! The pipeline end to end in memory: a synthetic scene scored against itself.

use std::sync::Arc;

use clothfit_cloth::dynamics::ClothState;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::{FrameEvaluator, FrameScorer, Observations};
use clothfit_cloth::scene::SceneData;
use clothfit_cloth::synth::{lift_corner, LiftCornerParams};

/// A small synthetic scene: its data, its true positions per frame, its true corner motion and
/// fabric.
fn small_scene() -> (SceneData, Vec<Vec<Vec3>>, Vec<Vec<Vec3>>, Fabric) {
    let params = LiftCornerParams {
        resolution: 8,
        frames: 30,
        image_size: (240, 180),
        ..Default::default()
    };
    let synth = lift_corner(&params).unwrap();
    let (data, frames) = synth.render(&Pose::default()).unwrap();
    (data, frames, synth.driven, synth.fabric)
}

#[test]
fn the_truth_scores_zero_and_an_offset_corner_does_not() {
    let (data, frames, driven, fabric) = small_scene();
    let mut evaluator = FrameEvaluator::new(
        &data.scene,
        &fabric,
        &Pose::default(),
        Arc::new(Observations::new(&data)),
    );
    // Replaying the true motion from the true start state reproduces the frame exactly.
    let mut state = ClothState::at_rest(frames[0].clone());
    for f in 1..30u32 {
        let err = evaluator.evaluate(f, &state, &driven[f as usize]).unwrap();
        assert_eq!(err, 0.0, "frame {f}");
        state = evaluator.state().clone();
        assert_eq!(state.positions, frames[f as usize], "frame {f} positions");
    }
    // Moving the lifted corner 5 cm shows in the fit cameras.
    let mut state = ClothState::at_rest(frames[0].clone());
    for f in 1..20u32 {
        evaluator.evaluate(f, &state, &driven[f as usize]).unwrap();
        state = evaluator.state().clone();
    }
    let off = [driven[20][0] + Vec3::new(0.05, 0.0, 0.0)];
    let err = evaluator.evaluate(20, &state, &off).unwrap();
    assert!(err > 0.01, "a 5 cm offset gave only {err}");
}

#[test]
fn the_fit_error_counts_fit_cameras_only() {
    let (data, frames, _, _) = small_scene();
    let mut scorer = FrameScorer::new(&data);
    let shifted: Vec<Vec3> = frames[10]
        .iter()
        .map(|p| p + Vec3::new(0.03, 0.0, 0.0))
        .collect();
    let all = scorer.score(10, &shifted).unwrap();
    let fit_only: f64 = all.iter().take(2).map(|s| s.normalised_xor).sum();
    assert!(
        all[2].normalised_xor > 0.0,
        "the validation camera sees the shift too"
    );
    assert_eq!(scorer.fit_error(10, &shifted).unwrap(), fit_only);
}
