use std::sync::{Arc, Mutex};

use clothfit_cloth::math::{Real, Vec3};
use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::{FrameEvaluator, Observations};
use clothfit_cloth::raster::BitMask;
use clothfit_cloth::scene::{CameraUse, Scene};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::apps::{Apps, AppsConfig, AppsResult, EvalOutcome, InlineEvaluator, Problem, Variable};

/// Settings of the simulated annealing that finds the cloth's pose on frame 0.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseSearchConfig {
    /// Proposals. Default 1500 (each renders the flat cloth in the fit cameras: ~100 µs).
    pub iterations: u32,
    /// First and last proposal spread of the position, m. Default 0.2 → 0.002.
    pub position_spread: (Real, Real),
    /// First and last proposal spread of the yaw, degrees. Default 40 → 0.2.
    pub yaw_spread: (Real, Real),
    /// Seed of the proposals. Default 0.
    pub seed: u64,
    /// Step tolerance of the pattern search that polishes the annealed pose, in m and
    /// degrees (the search stops at whichever is the finer fraction of its last spread, for
    /// both); `None` keeps the annealed pose. Default 1e-5 m and 0.001°.
    pub polish_tolerance: Option<(Real, Real)>,
}

impl Default for PoseSearchConfig {
    fn default() -> Self {
        PoseSearchConfig {
            iterations: 1500,
            position_spread: (0.2, 0.002),
            yaw_spread: (40.0, 0.2),
            seed: 0,
            polish_tolerance: Some((1e-5, 1e-3)),
        }
    }
}

/// The pose found and what it cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseEstimate {
    pub pose: Pose,
    /// Frame-0 fit error of the flat cloth in that pose.
    pub error: Real,
    pub evaluations: u64,
}

/// Finds where the flat cloth lies at frame 0 by simulated annealing over its centre (x, z)
/// and yaw, starting above the point where the fit cameras' silhouette centroids meet the
/// ground, then polishes the annealed pose by pattern search. Silhouettes of a flat square
/// cannot tell its corners apart: the caller resolves that symmetry (see [`symmetric_poses`]).
pub async fn estimate_pose(
    scene: &Scene,
    observations: &Arc<Observations>,
    config: &PoseSearchConfig,
) -> PoseEstimate {
    // Only frame 0's flat poses are scored here, never simulated, so the evaluator's own pose
    // (and with it the tracks' anchors) plays no part.
    let mut evaluator = FrameEvaluator::new(
        scene,
        &Fabric::default(),
        &Pose::default(),
        Arc::clone(observations),
    );
    let (w, h) = (scene.grid.width, scene.grid.height);
    let pose_of = |cx: Real, cz: Real, yaw: Real| {
        let p = Pose {
            origin: [0.0; 3],
            yaw_deg: yaw,
        };
        let centre = p.u_axis() * (w / 2.0) + p.v_axis() * (h / 2.0);
        Pose {
            origin: [cx - centre.x, 0.0, cz - centre.z],
            yaw_deg: yaw,
        }
    };
    let mut error_of = |pose: &Pose| evaluator.pose_error(scene, pose).unwrap_or(Real::INFINITY);
    let guess = ground_centroid(scene, observations).unwrap_or(Vec3::new(w / 2.0, 0.0, h / 2.0));
    let mut current = (guess.x, guess.z, 0.0);
    let mut current_error = error_of(&pose_of(current.0, current.1, current.2));
    let mut best = (current, current_error);
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let n = config.iterations.max(1);
    let t0 = (0.1 * current_error).max(1e-6);
    for k in 0..n {
        let s = k as Real / n as Real;
        let lerp = |(a, b): (Real, Real)| a * libm::pow(b / a, s);
        let (dp, dy) = (lerp(config.position_spread), lerp(config.yaw_spread));
        let temperature = t0 * libm::pow(1e-3, s);
        let candidate = (
            current.0 + dp * rng.gen_range(-1.0..1.0),
            current.1 + dp * rng.gen_range(-1.0..1.0),
            current.2 + dy * rng.gen_range(-1.0..1.0),
        );
        let e = error_of(&pose_of(candidate.0, candidate.1, candidate.2));
        let accept =
            e < current_error || rng.gen::<Real>() < libm::exp(-(e - current_error) / temperature);
        if accept {
            current = candidate;
            current_error = e;
            if e < best.1 {
                best = (candidate, e);
            }
        }
    }
    let mut evaluations = n as u64 + 1;
    let ((mut cx, mut cz, mut yaw), mut error) = best;
    if let Some(tolerance) = config.polish_tolerance {
        let spread = (config.position_spread.1, config.yaw_spread.1);
        let polished = polish((cx, cz, yaw), spread, tolerance, |x| {
            error_of(&pose_of(x.0, x.1, x.2))
        })
        .await;
        // A polish that cannot run (spreads of zero, say) keeps the annealed pose.
        if let Some(polished) = polished {
            evaluations += polished.evaluations;
            if polished.best_value < error {
                (cx, cz, yaw) = (polished.best_x[0], polished.best_x[1], polished.best_x[2]);
                error = polished.best_value;
            }
        }
    }
    PoseEstimate {
        pose: pose_of(cx, cz, normalise_degrees(yaw)),
        error,
        evaluations,
    }
}

/// A compass search from the annealed centre and yaw `start` within four of the annealing's
/// last proposal `spread` of it, its first steps two of them, down to `tolerance`. The
/// frame-0 error is sharp at the cloth's pose (a fifth of a millimetre off scores about
/// 0.001), far finer than the proposals the annealing ends with, and near it the error
/// falls steadily towards the pose, which a pattern search follows.
async fn polish(
    start: (Real, Real, Real),
    spread: (Real, Real),
    tolerance: (Real, Real),
    error_of: impl FnMut((Real, Real, Real)) -> Real + Send,
) -> Option<AppsResult> {
    // The box reaches four spreads either side: the first step, a quarter of it, is two.
    const REACH: Real = 4.0;
    let box_of =
        |at: Real, s: Real| Variable::linear(at - REACH * s, at + REACH * s).with_start(at);
    let variables = vec![
        box_of(start.0, spread.0),
        box_of(start.1, spread.0),
        box_of(start.2, spread.1),
    ];
    let step_tolerance = (tolerance.0 / spread.0).min(tolerance.1 / spread.1) / (2.0 * REACH);
    let config = AppsConfig {
        step_tolerance,
        // Any decrease counts: the error is exact, not noisy.
        sufficient_decrease: 0.0,
        deterministic: true,
        ..AppsConfig::default()
    };
    let error_of = Mutex::new(error_of);
    let objective = InlineEvaluator::new(|x: &[f64]| {
        let mut error_of = error_of.lock().unwrap_or_else(|p| p.into_inner());
        EvalOutcome::Value(error_of((x[0], x[1], x[2])))
    });
    let mut apps = Apps::new(Problem::new(variables).ok()?, config).ok()?;
    apps.run(&objective).await.ok()
}

/// Poses whose flat cloth covers exactly the same ground as `pose`: rotations about its
/// centre by 180° (and by ±90° for a square cloth).
pub fn symmetric_poses(scene: &Scene, pose: &Pose) -> Vec<Pose> {
    let (w, h) = (scene.grid.width, scene.grid.height);
    let centre = Vec3::from(pose.origin) + pose.u_axis() * (w / 2.0) + pose.v_axis() * (h / 2.0);
    let square = (w - h).abs() < 1e-9 * w.max(h);
    let turns: &[Real] = if square {
        &[0.0, 90.0, 180.0, 270.0]
    } else {
        &[0.0, 180.0]
    };
    turns
        .iter()
        .map(|turn| {
            let yaw = normalise_degrees(pose.yaw_deg + turn);
            let p = Pose {
                origin: [0.0; 3],
                yaw_deg: yaw,
            };
            let offset = p.u_axis() * (w / 2.0) + p.v_axis() * (h / 2.0);
            Pose {
                origin: [centre.x - offset.x, 0.0, centre.z - offset.z],
                yaw_deg: yaw,
            }
        })
        .collect()
}

fn normalise_degrees(yaw: Real) -> Real {
    (yaw + 180.0).rem_euclid(360.0) - 180.0
}

/// Where the rays through the fit cameras' frame-0 silhouette centroids meet the ground,
/// averaged. Ignores lens distortion: it is only a starting point.
fn ground_centroid(scene: &Scene, observations: &Observations) -> Option<Vec3> {
    let hits: Vec<Vec3> = scene
        .cameras
        .iter()
        .enumerate()
        .filter(|(_, c)| c.usage == CameraUse::Fit)
        .filter_map(|(i, c)| {
            let (u, v) = centroid(observations.observed(i, 0).ok()?.mask())?;
            let cam = &c.camera;
            let k_inv = cam.k().try_inverse()?;
            let dir = cam.r().transpose() * (k_inv * Vec3::new(u, v, 1.0));
            let origin = cam.centre();
            (dir.y.abs() > 1e-9)
                .then(|| origin + dir * (-origin.y / dir.y))
                .filter(|p| p.iter().all(|c| c.is_finite()))
        })
        .collect();
    (!hits.is_empty()).then(|| hits.iter().sum::<Vec3>() / hits.len() as Real)
}

/// Mean pixel centre of a mask's set pixels.
fn centroid(mask: &BitMask) -> Option<(Real, Real)> {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for y in 0..mask.height() {
        for (w, word) in mask.row(y).iter().enumerate() {
            let mut bits = *word;
            while bits != 0 {
                let x = w as u32 * 64 + bits.trailing_zeros();
                sx += x as Real + 0.5;
                sy += y as Real + 0.5;
                n += 1.0;
                bits &= bits - 1;
            }
        }
    }
    (n > 0.0).then(|| (sx / n, sy / n))
}
