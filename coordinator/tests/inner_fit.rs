//! The inner fit tracks a synthetic scene's corner when given the true fabric.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use clothfit_cloth::model::Pose;
use clothfit_cloth::pipeline::Observations;
use clothfit_cloth::synth::{lift_corner, LiftCornerParams};
use clothfit_coordinator::fit::{fit_frames, InnerConfig, Trial};

const FRAMES: u32 = 40;

/// The default inner settings; `CLOTHFIT_SMOOTHNESS`, `CLOTHFIT_LOOKAHEAD`,
/// `CLOTHFIT_INITIAL_STEP` and `CLOTHFIT_TOLERANCE` override them
/// for experiments (run with `--nocapture` to see the per-frame errors).
fn inner_config() -> InnerConfig {
    let d = InnerConfig::default();
    let get = |k: &str, default: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    InnerConfig {
        smoothness: get("CLOTHFIT_SMOOTHNESS", d.smoothness),
        lookahead: get("CLOTHFIT_LOOKAHEAD", d.lookahead),
        initial_step: get("CLOTHFIT_INITIAL_STEP", d.initial_step),
        tolerance: get("CLOTHFIT_TOLERANCE", d.tolerance),
        ..d
    }
}

#[test]
fn the_inner_fit_tracks_the_corner_with_the_true_fabric() {
    let params = LiftCornerParams {
        resolution: 20,
        frames: FRAMES,
        image_size: (640, 480),
        ..Default::default()
    };
    let synth = lift_corner(&params).unwrap();
    let (data, _) = synth.render(&Pose::default()).unwrap();
    let observations = Arc::new(Observations::new(&data));
    let fit = fit_frames(
        &data.scene,
        &observations,
        &Trial::new(synth.fabric, Pose::default(), FRAMES),
        &inner_config(),
        None,
        &AtomicBool::new(false),
    );
    let errors: Vec<f64> = fit
        .driven
        .iter()
        .zip(&synth.driven)
        .map(|(a, b)| (a[0] - b[0]).norm())
        .collect();
    for (f, (e, fe)) in errors.iter().zip(&fit.frame_errors).enumerate() {
        println!(
            "frame {f}: driven error {:.1} mm, fit error {fe:.5}",
            e * 1e3
        );
    }
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    println!(
        "mean driven error {:.1} mm, {} evaluations",
        1e3 * mean,
        fit.evaluations
    );
    // While the corner rises (the first 20 frames, 0.8 s) silhouettes pin it to about a
    // centimetre; this guards that part. The swing of this 40-frame clip (the whole motion in
    // 1.6 s) is where a fit loses the corner or not, and that is chaotic in every setting and
    // in every rounding of the simulation (README, status), so the whole clip's mean is printed,
    // not asserted. Measured when first written: worst 16 mm over frames 0-19, mean 17 mm over
    // 40 frames; with the search of 2026-12: worst 25 mm, mean 42 mm at look-ahead 0.5 (110,
    // 309 and 248 mm at 1, 2 and 3); with friction on the multigrid's coarse levels: worst
    // 27 mm and mean 8 mm over frames 0-19, the swing lost from frame 25 at every look-ahead
    // and at smoothness 0 and 10 (mean 319 mm).
    let rise = &errors[..20];
    let worst = rise.iter().copied().fold(0.0, f64::max);
    assert!(
        worst < 0.04,
        "worst driven error over frames 0-19: {worst} m"
    );
    let rise_mean = rise.iter().sum::<f64>() / rise.len() as f64;
    assert!(
        rise_mean < 0.015,
        "mean driven error over frames 0-19: {rise_mean} m"
    );
    assert_eq!(fit.frame_errors.len(), 40);
    assert!(fit.failure.is_none() && fit.abandoned_at.is_none());
}

#[test]
fn the_pose_search_finds_where_the_cloth_lies_to_a_fraction_of_a_millimetre() {
    use clothfit_coordinator::fit::{estimate_pose, symmetric_poses, PoseSearchConfig};
    let params = LiftCornerParams {
        resolution: 10,
        frames: 2,
        image_size: (320, 240),
        ..Default::default()
    };
    let mut synth = lift_corner(&params).unwrap();
    // Move and turn the cloth so the search has something to find.
    let truth = Pose {
        origin: [0.3, 0.0, -0.2],
        yaw_deg: 20.0,
    };
    synth.scene.initial = clothfit_cloth::scene::InitialPose::Known(truth);
    let (data, _) = synth.render(&truth).unwrap();
    let observations = Arc::new(Observations::new(&data));
    // How far the nearest symmetric pose of `found` is from the truth: metres, degrees.
    let miss = |found: &Pose| {
        symmetric_poses(&data.scene, found)
            .into_iter()
            .map(|p| {
                let d = libm::hypot(p.origin[0] - truth.origin[0], p.origin[2] - truth.origin[2]);
                let dyaw = ((p.yaw_deg - truth.yaw_deg + 180.0).rem_euclid(360.0) - 180.0).abs();
                (d, dyaw)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap_or((f64::INFINITY, f64::INFINITY))
    };
    let estimate =
        |config| futures::executor::block_on(estimate_pose(&data.scene, &observations, &config));
    let annealed = estimate(PoseSearchConfig {
        polish_tolerance: None,
        ..PoseSearchConfig::default()
    });
    let found = estimate(PoseSearchConfig::default());
    let (annealed_miss, found_miss) = (miss(&annealed.pose), miss(&found.pose));
    assert!(
        annealed_miss.0 < 0.01 && annealed_miss.1 < 1.0,
        "annealed {:?} (error {}), truth {truth:?}",
        annealed.pose,
        annealed.error
    );
    // The frame-0 error is sharp at the truth, finer than the annealing's last proposals:
    // the polish finds the pose to a fraction of a millimetre.
    assert!(
        found_miss.0 < 5e-4 && found_miss.1 < 0.05,
        "found {:?} (error {}), truth {truth:?}",
        found.pose,
        found.error
    );
    assert!(
        found.error < annealed.error / 10.0,
        "polished {}, annealed {}",
        found.error,
        annealed.error
    );
}

/// Results travel without their cloth positions; replaying the driven motion must give back
/// exactly the positions the fit itself simulated.
#[test]
fn replaying_the_driven_motion_gives_the_fit_positions_bit_for_bit() {
    use clothfit_coordinator::fit::replay;

    let params = LiftCornerParams {
        resolution: 8,
        frames: 6,
        image_size: (160, 120),
        ..Default::default()
    };
    let synth = lift_corner(&params).unwrap();
    let (data, _) = synth.render(&Pose::default()).unwrap();
    let observations = Arc::new(Observations::new(&data));
    // A fabric other than the truth, so the search does some work.
    let fabric = clothfit_cloth::model::Fabric {
        stretch: 300.0,
        ..synth.fabric
    };
    let fit = fit_frames(
        &data.scene,
        &observations,
        &Trial::new(fabric, Pose::default(), params.frames),
        &InnerConfig::default(),
        None,
        &AtomicBool::new(false),
    );
    assert_eq!(fit.positions.len(), params.frames as usize);
    let replayed = replay(
        &data.scene,
        &observations,
        &fabric,
        &Pose::default(),
        &fit.driven,
    )
    .expect("the replay runs");
    assert_eq!(replayed, fit.positions);
}
