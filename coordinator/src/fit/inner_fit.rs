use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use clothfit_cloth::dynamics::ClothState;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::{FrameEvaluator, Observations};
use clothfit_cloth::scene::Scene;

use crate::apps::{Apps, AppsConfig, EvalOutcome, InlineEvaluator, Problem, Variable};

use super::InnerConfig;

/// The outcome of one inner fit: the driven motion found frame by frame for one fabric.
#[derive(Clone, Debug, PartialEq)]
pub struct InnerFit {
    /// Σ over the fitted frames of the per-frame fit error; a lower bound when abandoned.
    pub total_error: f64,
    /// Fit error per frame (frame 0 included).
    pub frame_errors: Vec<f64>,
    /// Driven positions per frame, `driven[frame][point]`.
    pub driven: Vec<Vec<Vec3>>,
    /// Cloth positions per frame.
    pub positions: Vec<Vec<Vec3>>,
    /// Simulations of one frame run.
    pub evaluations: u64,
    /// The frame at which the partial error passed the abandonment bound, if it did.
    pub abandoned_at: Option<u32>,
    /// Why the fit could not go on (every candidate of a frame diverged), if it could not.
    pub failure: Option<String>,
}

/// Fits the driven points frame by frame for `fabric`: each frame is a pattern search over the
/// driven positions (3 values per point) started from the previous frame's state, around the
/// position its motion predicts. Stops early once the running total exceeds `abandon_above`,
/// or when `cancel` is set.
#[allow(clippy::too_many_arguments)]
pub fn fit_frames(
    scene: &Scene,
    observations: &Arc<Observations>,
    fabric: &Fabric,
    pose: &Pose,
    frames: u32,
    config: &InnerConfig,
    abandon_above: Option<f64>,
    cancel: &AtomicBool,
) -> InnerFit {
    let evaluator = Arc::new(Mutex::new(FrameEvaluator::new(
        scene,
        fabric,
        pose,
        Arc::clone(observations),
    )));
    let start = ClothState::at_rest(scene.grid.flat_positions(pose));
    let rest: Vec<Vec3> = scene
        .driven
        .iter()
        .map(|d| start.positions[d.index])
        .collect();
    let first_error = lock(&evaluator)
        .scorer()
        .fit_error(0, &start.positions)
        .unwrap_or(f64::INFINITY);
    let mut fit = InnerFit {
        total_error: first_error,
        frame_errors: vec![first_error],
        driven: vec![rest],
        positions: vec![start.positions.clone()],
        evaluations: 0,
        abandoned_at: None,
        failure: None,
    };
    let mut state = Arc::new(start);
    for frame in 1..frames {
        if cancel.load(Ordering::Relaxed) {
            fit.abandoned_at = Some(frame);
            return fit;
        }
        let predicted = predict(&fit.driven, config.warm_start);
        let lookahead = frame + 1 < frames;
        let outcome = fit_one_frame(
            frame,
            &state,
            &predicted,
            &fit.driven,
            lookahead,
            &evaluator,
            config,
        );
        fit.evaluations += outcome.evaluations;
        let Some((targets, _search_value)) = outcome.best else {
            fit.failure = Some(format!("frame {frame}: {}", outcome.reason));
            fit.total_error = f64::INFINITY;
            return fit;
        };
        // Re-run the winner to get its end state (the search keeps values, not states).
        let mut ev = lock(&evaluator);
        // The search's value may include the smoothness and look-ahead terms; the frame's
        // error is the silhouette error alone.
        let error = match ev.evaluate(frame, &state, &targets) {
            Ok(e) => e,
            Err(e) => {
                fit.failure = Some(format!("frame {frame}: {e}"));
                fit.total_error = f64::INFINITY;
                return fit;
            }
        };
        fit.evaluations += 1;
        state = Arc::new(ev.state().clone());
        drop(ev);
        fit.total_error += error;
        fit.frame_errors.push(error);
        fit.driven.push(targets);
        fit.positions.push(state.positions.clone());
        if abandon_above.is_some_and(|bound| fit.total_error > bound) && frame + 1 < frames {
            fit.abandoned_at = Some(frame);
            return fit;
        }
    }
    fit
}

/// The cloth positions of every frame when `driven` moves the driven points from `pose`: the
/// same simulation, step for step, as the inner fit that found `driven`.
pub fn replay(
    scene: &Scene,
    observations: &Arc<Observations>,
    fabric: &Fabric,
    pose: &Pose,
    driven: &[Vec<Vec3>],
) -> Result<Vec<Vec<Vec3>>, String> {
    let mut evaluator = FrameEvaluator::new(scene, fabric, pose, Arc::clone(observations));
    let mut state = ClothState::at_rest(scene.grid.flat_positions(pose));
    let mut positions = vec![state.positions.clone()];
    for (frame, targets) in (1..).zip(driven.iter().skip(1)) {
        evaluator
            .evaluate(frame, &state, targets)
            .map_err(|e| format!("replaying frame {frame}: {e}"))?;
        state = evaluator.state().clone();
        positions.push(state.positions.clone());
    }
    Ok(positions)
}

struct FrameOutcome {
    best: Option<(Vec<Vec3>, f64)>,
    evaluations: u64,
    reason: String,
}

fn fit_one_frame(
    frame: u32,
    state: &Arc<ClothState>,
    predicted: &[Vec3],
    history: &[Vec<Vec3>],
    lookahead: bool,
    evaluator: &Arc<Mutex<FrameEvaluator>>,
    config: &InnerConfig,
) -> FrameOutcome {
    let range = 2.0 * config.radius;
    let variables: Vec<Variable> = predicted
        .iter()
        .flat_map(|p| (0..3).map(move |axis| p[axis]))
        .enumerate()
        .map(|(k, centre)| {
            // Driven points stay on or above the ground.
            let lower = if k % 3 == 1 {
                (centre - config.radius).max(0.0)
            } else {
                centre - config.radius
            };
            let upper = (centre + config.radius).max(lower + range * 1e-3);
            Variable::linear(lower, upper).with_start(centre.clamp(lower, upper))
        })
        .collect();
    let problem = match Problem::new(variables) {
        Ok(p) => p,
        Err(e) => {
            return FrameOutcome {
                best: None,
                evaluations: 0,
                reason: e.to_string(),
            }
        }
    };
    let apps = AppsConfig {
        initial_step: config.initial_step / range,
        step_tolerance: config.tolerance / range,
        max_evaluations: Some(config.max_evaluations),
        deterministic: true,
        ..AppsConfig::default()
    };
    let last = history.last().cloned().unwrap_or_default();
    let before = history.len().checked_sub(2).map(|k| history[k].clone());
    let (smoothness, lookahead_weight) = (
        config.smoothness,
        if lookahead { config.lookahead } else { 0.0 },
    );
    let objective = {
        let evaluator = Arc::clone(evaluator);
        let state = Arc::clone(state);
        InlineEvaluator::new(move |x: &[f64]| {
            let targets = to_points(x);
            let mut ev = lock(&evaluator);
            let mut value = match ev.evaluate(frame, &state, &targets) {
                Ok(err) => err,
                Err(e) => return EvalOutcome::failed(e.to_string()),
            };
            if let Some(before) = before.as_ref().filter(|_| smoothness > 0.0) {
                // Penalise acceleration: the hand moving the cloth moves smoothly, while a
                // per-frame search left alone jitters to fit each frame's noise.
                let acc: f64 = targets
                    .iter()
                    .zip(&last)
                    .zip(before)
                    .map(|((p, q), r)| (p - 2.0 * q + r).norm_squared())
                    .sum();
                value += smoothness * acc;
            }
            if lookahead_weight > 0.0 {
                // Score the momentum too: carry on at this frame's velocity for one more frame.
                let next: Vec<Vec3> = targets
                    .iter()
                    .zip(&last)
                    .map(|(p, q)| p + (p - q))
                    .collect();
                let reached = ev.state().clone();
                match ev.evaluate(frame + 1, &reached, &next) {
                    Ok(err) => value += lookahead_weight * err,
                    Err(e) => return EvalOutcome::failed(e.to_string()),
                }
            }
            EvalOutcome::Value(value)
        })
    };
    let result = Apps::new(problem, apps)
        .and_then(|mut search| futures::executor::block_on(search.run(&objective)));
    match result {
        Ok(r) => FrameOutcome {
            best: Some((to_points(&r.best_x), r.best_value)),
            evaluations: r.evaluations,
            reason: String::new(),
        },
        Err(e) => FrameOutcome {
            best: None,
            evaluations: 0,
            reason: e.to_string(),
        },
    }
}

/// Where the driven points should be next: constant velocity from the last two frames.
fn predict(driven: &[Vec<Vec3>], warm_start: bool) -> Vec<Vec3> {
    let last = &driven[driven.len() - 1];
    match driven.len().checked_sub(2).filter(|_| warm_start) {
        Some(k) => last
            .iter()
            .zip(&driven[k])
            .map(|(p, q)| p + (p - q))
            .collect(),
        None => last.clone(),
    }
}

fn to_points(x: &[f64]) -> Vec<Vec3> {
    x.chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect()
}

/// Locks a mutex that no panic can poison in practice (evaluations catch their own errors);
/// if one did, the data is still a valid evaluator.
fn lock(m: &Mutex<FrameEvaluator>) -> std::sync::MutexGuard<'_, FrameEvaluator> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}
