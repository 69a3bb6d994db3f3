//! The pipeline end to end in memory: a synthetic scene scored against itself.

use std::sync::Arc;

use clothfit_cloth::dynamics::ClothState;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{Fabric, FabricParam, Pose};
use clothfit_cloth::pipeline::{
    simulate_frames, simulate_observed_frames, Attraction, FrameEvaluator, FrameScorer,
    Observations, TRACK_REACH,
};
use clothfit_cloth::raster::{BitMask, PrintMap, PrintRenderer, PRINT_MAP_SIZE};
use clothfit_cloth::scene::{
    CameraUse, PrintSettings, SceneData, SilhouettePull, TrackingSettings,
};
use clothfit_cloth::synth::{lift_corner, LiftCornerParams};
use clothfit_cloth::tracks::{Anchor, AttractorSettings, Observation, Target, Tracks};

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

/// The small scene with one marker holding the corner opposite the driven one up in the air
/// from frame 1 on.
fn tracked(data: &SceneData) -> SceneData {
    let grid = &data.scene.grid;
    let marker = Observation {
        feature: Some(0),
        anchor: Anchor::Rest {
            x: grid.width,
            z: grid.height,
        },
        target: Target::Point {
            position: [grid.width, 0.5, grid.height],
        },
    };
    let mut data = data.clone();
    data.scene.tracking = Some(TrackingSettings {
        tracks: "tracks/t.json".into(),
        attractor: AttractorSettings::linear(20.0),
        score: 0.0,
    });
    data.tracks = Some(Tracks {
        method: "test".into(),
        frames: vec![vec![], vec![marker; 1], vec![marker; 1]],
    });
    data
}

#[test]
fn tracks_pull_the_cloth_and_only_a_scene_with_them_is_pulled() {
    let (data, frames, driven, fabric) = small_scene();
    assert_eq!(Attraction::of(&data), None);
    let pose = Pose::default();
    let observed = |data: &SceneData| {
        let observations = Arc::new(Observations::new(data));
        simulate_observed_frames(&data.scene, &fabric, &pose, &driven, &observations).unwrap()
    };
    let plain = observed(&data);
    assert_eq!(plain, frames, "no attraction: the run is the untracked one");
    assert_eq!(
        plain,
        simulate_frames(&data.scene, &fabric, &pose, &driven).unwrap()
    );

    let data = tracked(&data);
    assert!(Attraction::of(&data).is_some());
    let pulled = observed(&data);
    let corner = data
        .scene
        .grid
        .index(data.scene.grid.nu - 1, data.scene.grid.nv - 1);
    assert_eq!(pulled[0], frames[0], "frame 0 lies flat either way");
    for f in 1..3 {
        assert!(
            pulled[f][corner].y > frames[f][corner].y + 1e-4,
            "frame {f}: corner at y = {} pulled, {} not",
            pulled[f][corner].y,
            frames[f][corner].y
        );
    }

    // The fit's evaluator runs the same pulled simulation.
    let mut evaluator = FrameEvaluator::new(
        &data.scene,
        &fabric,
        &pose,
        Arc::new(Observations::new(&data)),
    );
    evaluator
        .evaluate(1, &ClothState::at_rest(frames[0].clone()), &driven[1])
        .unwrap();
    assert_eq!(evaluator.state().positions, pulled[1]);
}

#[test]
fn scoring_tracks_add_their_capped_distance_to_the_fit_error_and_pull_on_nothing() {
    let (data, frames, driven, fabric) = small_scene();
    let grid = &data.scene.grid;
    let corner = grid.index(grid.nu - 1, grid.nv - 1);
    let marker = |p: Vec3| Observation {
        feature: None,
        anchor: Anchor::Rest {
            x: grid.width,
            z: grid.height,
        },
        target: Target::Point {
            position: [p.x, p.y, p.z],
        },
    };
    // Frame 1's marker is 1 cm off the true corner; frame 2's is half a metre above it.
    let tracks = Tracks {
        method: "test".into(),
        frames: vec![
            vec![],
            vec![marker(frames[1][corner] + Vec3::new(0.01, 0.0, 0.0))],
            vec![marker(frames[2][corner] + Vec3::new(0.0, 0.5, 0.0))],
        ],
    };
    let mut data = data.clone();
    data.scene.tracking = Some(TrackingSettings {
        tracks: "tracks/t.json".into(),
        attractor: AttractorSettings::linear(0.0),
        score: 2.0,
    });
    data.tracks = Some(tracks);
    let mut evaluator = FrameEvaluator::new(
        &data.scene,
        &fabric,
        &Pose::default(),
        Arc::new(Observations::new(&data)),
    );

    let start = ClothState::at_rest(frames[0].clone());
    let err = evaluator.evaluate(1, &start, &driven[1]).unwrap();
    assert_eq!(
        evaluator.state().positions,
        frames[1],
        "a zero stiffness pulls on nothing"
    );
    assert!((err - 2.0 * 0.01).abs() < 1e-9, "frame 1 error {err}");

    let state = evaluator.state().clone();
    let err = evaluator.evaluate(2, &state, &driven[2]).unwrap();
    assert_eq!(evaluator.state().positions, frames[2]);
    assert!(
        (err - 2.0 * TRACK_REACH).abs() < 1e-9,
        "a far marker costs its reach: frame 2 error {err}"
    );

    // Frame 3 has no observations: the silhouettes alone, which the truth matches.
    let state = evaluator.state().clone();
    assert_eq!(evaluator.evaluate(3, &state, &driven[3]).unwrap(), 0.0);
}

/// Mean distance, m, of `run`'s particles from `truth`'s over every frame.
fn mean_distance(run: &[Vec<Vec3>], truth: &[Vec<Vec3>]) -> f64 {
    let (sum, count) = run
        .iter()
        .zip(truth)
        .flat_map(|(a, b)| a.iter().zip(b))
        .fold((0.0, 0), |(s, n), (p, q)| (s + (p - q).norm(), n + 1));
    sum / f64::from(count)
}

#[test]
fn silhouettes_pull_a_mismatched_cloth_toward_the_observed_one() {
    let (data, frames, driven, fabric) = small_scene();
    let mut soft = fabric;
    soft.set(FabricParam::Stretch, 0.1 * fabric.get(FabricParam::Stretch));
    let pose = Pose::default();
    let observed = |data: &SceneData| {
        let observations = Arc::new(Observations::new(data));
        simulate_observed_frames(&data.scene, &soft, &pose, &driven, &observations).unwrap()
    };
    let plain = observed(&data);
    assert_eq!(
        plain,
        simulate_frames(&data.scene, &soft, &pose, &driven).unwrap(),
        "no [silhouette_pull]: not pulled"
    );
    let mut pulled = data.clone();
    pulled.scene.silhouette_pull = Some(SilhouettePull {
        rate: 1600.0,
        reach: SilhouettePull::DEFAULT_REACH,
    });
    let observations = Arc::new(Observations::new(&pulled));
    assert_eq!(
        simulate_observed_frames(&pulled.scene, &fabric, &pose, &driven, &observations).unwrap(),
        frames,
        "a cloth that matches what was seen is not pulled"
    );
    let pulled = observed(&pulled);
    let (off, pulled_off) = (
        mean_distance(&plain, &frames),
        mean_distance(&pulled, &frames),
    );
    // 12 % closer on this scene (22 % when it was simulated at the CG tolerance 1e-5): how far
    // the soft cloth strays in each frame is chance, so the margin is loose.
    assert!(
        off > 0.005 && pulled_off < 0.9 * off,
        "{:.1} mm off the truth pulled, {:.1} mm not",
        1e3 * pulled_off,
        1e3 * off
    );
}

/// The small scene with a `[print]` of `weight`: bands printed on the cloth, and the fit
/// cameras' prints of the true frames.
fn printed(data: &SceneData, frames: &[Vec<Vec3>], weight: f64) -> SceneData {
    let n = PRINT_MAP_SIZE;
    let map = PrintMap::new(BitMask::from_fn(n, n, |a, b| (a / 16 + b / 24) % 3 == 0));
    let grid = &data.scene.grid;
    let uvs = grid.uvs();
    let triangles = grid.triangles();
    let mut renderer = PrintRenderer::new();
    let prints = data
        .scene
        .cameras
        .iter()
        .map(|c| match c.usage {
            CameraUse::Fit => frames
                .iter()
                .map(|x| {
                    renderer
                        .render(&c.camera, x, &uvs, &triangles, &map)
                        .0
                        .clone()
                })
                .collect(),
            CameraUse::Validate => Vec::new(),
        })
        .collect();
    let mut data = data.clone();
    data.scene.print = Some(PrintSettings {
        masks: "prints".into(),
        weight,
    });
    data.prints = Some(prints);
    data
}

#[test]
fn the_print_tells_a_half_turned_cloth_from_the_true_one_where_silhouettes_cannot() {
    let (data, frames, driven, fabric) = small_scene();
    let pose = Pose::default();
    // The flat cloth turned half a turn about its centre: every particle where its opposite
    // lay, the same outline; its driven corner held where it now lies.
    let rest = ClothState::at_rest(frames[0].clone());
    let turned = ClothState::at_rest(frames[0].iter().rev().copied().collect());
    let turned_corner = [turned.positions[data.scene.driven[0].index]];
    let errors = |data: &SceneData| {
        let observations = Arc::new(Observations::new(data));
        let mut evaluator = FrameEvaluator::new(&data.scene, &fabric, &pose, observations);
        let truth = evaluator.evaluate(1, &rest, &driven[1]).unwrap();
        (
            truth,
            evaluator.evaluate(1, &turned, &turned_corner).unwrap(),
        )
    };
    let (truth, half_turn) = errors(&data);
    assert!(
        truth < 1e-3 && half_turn < 1e-3,
        "{truth}, {half_turn}: the silhouettes agree"
    );
    assert!(Observations::new(&data)
        .print_map(&data.scene.grid, &pose)
        .is_none());

    let (truth, half_turn) = errors(&printed(&data, &frames, 1.0));
    // Frame 0's print, read back off the cameras, differs from the printed bands only at
    // their edges.
    assert!(truth < 0.3, "the true cloth's print error is {truth}");
    assert!(
        half_turn > truth + 1.0,
        "the half-turned cloth scores {half_turn} against the true one's {truth}"
    );
}

#[test]
fn a_coarser_cloth_is_scored_with_its_own_triangles() {
    let (data, _, _, fabric) = small_scene();
    let coarse = data.scene.coarsened(4).expect("a coarser grid");
    let pose = Pose::default();
    let observations = Arc::new(Observations::new(&data));
    let mut evaluator = FrameEvaluator::new(&coarse, &fabric, &pose, observations);
    assert_eq!(evaluator.scorer().triangles(), coarse.grid.triangles());
    // The flat coarse cloth covers what the scene's did at frame 0, but for its rims' pixels.
    let error = evaluator.pose_error(&coarse, &pose).unwrap();
    assert!(error < 0.05, "{error}");
}
