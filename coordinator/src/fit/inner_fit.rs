use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use clothfit_cloth::camera::Camera;
use clothfit_cloth::dynamics::ClothState;
use clothfit_cloth::geometry::Aabb;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::{FrameEvaluator, FrameScorer, Observations};
use clothfit_cloth::scene::Scene;

use crate::apps::{Apps, AppsConfig, EvalOutcome, Evaluator, Problem, Variable};

use super::frame_step::{FrameStep, FrameStepper, LocalSteps, StartState};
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

/// Fits the driven points frame by frame for `fabric`, on the calling thread: each frame is a
/// pattern search over the driven positions (3 values per point) started from the previous
/// frame's state, around the position its motion predicts. Stops early once the running
/// total exceeds `abandon_above`, or when `cancel` is set.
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
    let steps = LocalSteps::new(scene, fabric, pose, observations);
    futures::executor::block_on(fit_frames_with(
        &steps,
        scene,
        observations,
        pose,
        frames,
        config,
        abandon_above,
        cancel,
    ))
}

/// [`fit_frames`] with each frame's trials run by `steps` (for `pose` and the fabric it was
/// made for), which may run them anywhere and several at once; the search folds them in a
/// fixed order, so the fit is the same wherever they run.
#[allow(clippy::too_many_arguments)]
pub async fn fit_frames_with(
    steps: &impl FrameStepper,
    scene: &Scene,
    observations: &Arc<Observations>,
    pose: &Pose,
    frames: u32,
    config: &InnerConfig,
    abandon_above: Option<f64>,
    cancel: &AtomicBool,
) -> InnerFit {
    let start = ClothState::at_rest(scene.grid.flat_positions(pose));
    let rest: Vec<Vec3> = scene
        .driven
        .iter()
        .map(|d| start.positions[d.index])
        .collect();
    let first_error = FrameScorer::shared(Arc::clone(observations))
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
    let workspace = Workspace::of(scene, &start.positions);
    let mut state = StartState::new(start);
    for frame in 1..frames {
        if cancel.load(Ordering::Relaxed) {
            fit.abandoned_at = Some(frame);
            return fit;
        }
        let last = &fit.driven[fit.driven.len() - 1];
        let inside: Vec<bool> = last.iter().map(|p| workspace.contains(p)).collect();
        let mut predicted = predict(&fit.driven, config.warm_start);
        if !workspace.keeps(&inside, &predicted) {
            predicted.clone_from(last);
        }
        let lookahead = frame + 1 < frames;
        let outcome = fit_one_frame(
            steps,
            frame,
            &state,
            &predicted,
            &fit.driven,
            FrameContext {
                lookahead,
                workspace: &workspace,
                inside: &inside,
            },
            config,
        )
        .await;
        fit.evaluations += outcome.evaluations;
        let Some((mut targets, _search_value)) = outcome.best else {
            fit.failure = Some(format!("frame {frame}: {}", outcome.reason));
            fit.total_error = f64::INFINITY;
            return fit;
        };
        if outcome.blind {
            // No trial changed what the cameras see (the simulated cloth is out of their
            // view): the prediction would coast on, ever faster, so the points stay put.
            tracing::debug!(frame, "the cameras cannot see the driven points move");
            targets.clone_from(&fit.driven[fit.driven.len() - 1]);
        }
        // Re-run the winner to get its end state (the search keeps values, not states). The
        // search's value may include the smoothness and look-ahead terms; the frame's error
        // is the silhouette error alone.
        let rerun = steps
            .step(FrameStep {
                frame,
                start: Arc::clone(&state),
                targets: targets.clone(),
                lookahead: None,
                keep_state: true,
            })
            .await;
        let (error, reached) = match rerun {
            Ok(v) => match v.reached {
                Some(reached) => (v.error, reached),
                None => {
                    fit.failure = Some(format!("frame {frame}: the step sent no state back"));
                    fit.total_error = f64::INFINITY;
                    return fit;
                }
            },
            Err(e) => {
                fit.failure = Some(format!("frame {frame}: {e}"));
                fit.total_error = f64::INFINITY;
                return fit;
            }
        };
        fit.evaluations += 1;
        fit.positions.push(reached.positions.clone());
        state = StartState::new(reached);
        fit.total_error += error;
        fit.frame_errors.push(error);
        fit.driven.push(targets);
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

/// Where the driven points may go: into the view of a fit camera, and no further than one
/// cloth diagonal from where the cloth lay. A point outside it changes nothing the cameras see,
/// or drags the whole cloth out of sight, so a search that lost the cloth would coast there.
struct Workspace<'a> {
    cameras: Vec<&'a Camera>,
    reach: Aabb,
}

impl<'a> Workspace<'a> {
    fn of(scene: &'a Scene, start: &[Vec3]) -> Workspace<'a> {
        let cloth = Aabb::around(start.iter().copied());
        Workspace {
            cameras: scene
                .cameras
                .iter()
                .filter(|c| c.usage.is_fit())
                .map(|c| &c.camera)
                .collect(),
            reach: cloth.inflated((cloth.max - cloth.min).norm()),
        }
    }

    fn contains(&self, p: &Vec3) -> bool {
        self.reach.overlaps(&Aabb::around([*p]))
            && self.cameras.iter().any(|camera| {
                camera.project(p).is_some_and(|q| {
                    (0.0..f64::from(camera.width())).contains(&q.x)
                        && (0.0..f64::from(camera.height())).contains(&q.y)
                })
            })
    }

    /// Whether every point that was `inside` still is at `points`.
    fn keeps(&self, inside: &[bool], points: &[Vec3]) -> bool {
        inside
            .iter()
            .zip(points)
            .all(|(&was, p)| !was || self.contains(p))
    }
}

/// What one frame's search needs besides its start and settings.
struct FrameContext<'a> {
    /// Score the next frame too.
    lookahead: bool,
    workspace: &'a Workspace<'a>,
    /// Which driven points were inside the workspace at the previous frame.
    inside: &'a [bool],
}

struct FrameOutcome {
    best: Option<(Vec<Vec3>, f64)>,
    evaluations: u64,
    /// Every trial scored the same silhouette error: the search had nothing to go by.
    blind: bool,
    reason: String,
}

async fn fit_one_frame(
    steps: &impl FrameStepper,
    frame: u32,
    state: &Arc<StartState>,
    predicted: &[Vec3],
    history: &[Vec<Vec3>],
    context: FrameContext<'_>,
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
    let failed = |reason: String| FrameOutcome {
        best: None,
        evaluations: 0,
        blind: false,
        reason,
    };
    let apps = AppsConfig {
        initial_step: config.initial_step / range,
        step_tolerance: config.tolerance / range,
        max_evaluations: Some(config.max_evaluations),
        deterministic: true,
        ..AppsConfig::default()
    };
    let search = match Problem::new(variables).and_then(|p| Apps::new(p, apps)) {
        Ok(s) => s,
        Err(e) => return failed(e.to_string()),
    };
    let objective = FrameObjective {
        steps,
        frame,
        start: state,
        last: history.last().cloned().unwrap_or_default(),
        before: history.len().checked_sub(2).map(|k| history[k].clone()),
        smoothness: config.smoothness,
        lookahead: if context.lookahead {
            config.lookahead
        } else {
            0.0
        },
        workspace: context.workspace,
        inside: context.inside,
        seen: Mutex::new((f64::INFINITY, f64::NEG_INFINITY, 0)),
    };
    let mut search = search;
    match search.run(&objective).await {
        Ok(r) => FrameOutcome {
            best: Some((to_points(&r.best_x), r.best_value)),
            evaluations: r.evaluations,
            blind: objective.is_flat(),
            reason: String::new(),
        },
        Err(e) => failed(e.to_string()),
    }
}

/// One frame's search objective: the silhouette error of the driven points at `x`, plus the
/// smoothness and look-ahead terms.
struct FrameObjective<'a, S> {
    steps: &'a S,
    frame: u32,
    start: &'a Arc<StartState>,
    /// The driven points one and two frames back.
    last: Vec<Vec3>,
    before: Option<Vec<Vec3>>,
    smoothness: f64,
    lookahead: f64,
    workspace: &'a Workspace<'a>,
    /// Which driven points were inside the workspace at the previous frame: those may not
    /// leave it.
    inside: &'a [bool],
    /// The lowest and highest silhouette terms scored so far, and how many.
    seen: Mutex<(f64, f64, u64)>,
}

impl<S> FrameObjective<'_, S> {
    fn record(&self, silhouettes: f64) {
        let mut seen = self.seen.lock().unwrap_or_else(|p| p.into_inner());
        let (low, high, count) = &mut *seen;
        *low = low.min(silhouettes);
        *high = high.max(silhouettes);
        *count += 1;
    }

    /// Whether at least two trials were scored and all alike.
    fn is_flat(&self) -> bool {
        let (low, high, count) = *self.seen.lock().unwrap_or_else(|p| p.into_inner());
        count > 1 && low == high
    }
}

impl<S: FrameStepper> Evaluator for FrameObjective<'_, S> {
    fn evaluate(&self, x: &[f64]) -> impl Future<Output = EvalOutcome> + Send {
        let targets = to_points(x);
        // Penalise acceleration: the hand moving the cloth moves smoothly, while a per-frame
        // search left alone jitters to fit each frame's noise.
        let acceleration = self
            .before
            .as_ref()
            .filter(|_| self.smoothness > 0.0)
            .map(|before| {
                targets
                    .iter()
                    .zip(&self.last)
                    .zip(before)
                    .map(|((p, q), r)| (p - 2.0 * q + r).norm_squared())
                    .sum::<f64>()
            });
        // Score the momentum too: carry on at this frame's velocity for one more frame.
        let next = (self.lookahead > 0.0).then(|| {
            targets
                .iter()
                .zip(&self.last)
                .map(|(p, q)| p + (p - q))
                .collect()
        });
        let step = self.workspace.keeps(self.inside, &targets).then(|| {
            self.steps.step(FrameStep {
                frame: self.frame,
                start: Arc::clone(self.start),
                targets,
                lookahead: next,
                keep_state: false,
            })
        });
        let (smoothness, lookahead) = (self.smoothness, self.lookahead);
        async move {
            let Some(step) = step else {
                return EvalOutcome::failed("a driven point would leave the workspace");
            };
            let value = match step.await {
                Ok(v) => v,
                Err(reason) => return EvalOutcome::failed(reason),
            };
            let mut silhouettes = value.error;
            if let Some(next_error) = value.lookahead_error {
                silhouettes += lookahead * next_error;
            }
            self.record(silhouettes);
            EvalOutcome::Value(match acceleration {
                Some(acc) => silhouettes + smoothness * acc,
                None => silhouettes,
            })
        }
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

#[cfg(test)]
mod tests {
    use super::super::StepValue;
    use super::*;

    /// The corner moves 1 cm a frame and the cameras see it up to frame `BLIND_FROM`; after
    /// that every trial scores the same.
    struct FadingView;

    const BLIND_FROM: u32 = 5;

    fn truth(frame: u32) -> Vec3 {
        Vec3::new(0.01, 0.005, 0.0) * f64::from(frame)
    }

    fn error(frame: u32, targets: &[Vec3]) -> f64 {
        if frame >= BLIND_FROM {
            1.0
        } else {
            100.0 * (targets[0] - truth(frame)).norm_squared()
        }
    }

    impl FrameStepper for FadingView {
        fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
            std::future::ready(Ok(StepValue {
                error: error(step.frame, &step.targets),
                lookahead_error: step.lookahead.map(|next| error(step.frame + 1, &next)),
                reached: step.keep_state.then(|| step.start.state.clone()),
            }))
        }
    }

    /// Every frame scores better the further the corner goes along +x.
    struct Lure;

    impl FrameStepper for Lure {
        fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
            std::future::ready(Ok(StepValue {
                error: (-step.targets[0].x).exp(),
                lookahead_error: step.lookahead.map(|next| (-next[0].x).exp()),
                reached: step.keep_state.then(|| step.start.state.clone()),
            }))
        }
    }

    /// Runs a 20-frame inner fit of a small lift-corner scene with `steps`.
    fn fit_with(steps: &impl FrameStepper) -> (Scene, InnerFit) {
        let frames = 20;
        let data = super::super::small_lift_corner(frames);
        let observations = Arc::new(Observations::new(&data));
        let fit = futures::executor::block_on(fit_frames_with(
            steps,
            &data.scene,
            &observations,
            &Pose::default(),
            frames,
            &InnerConfig::default(),
            None,
            &AtomicBool::new(false),
        ));
        assert!(fit.failure.is_none(), "{:?}", fit.failure);
        (data.scene, fit)
    }

    #[test]
    fn driven_points_do_not_leave_the_workspace() {
        let (scene, fit) = fit_with(&Lure);
        let workspace = Workspace::of(&scene, &scene.grid.flat_positions(&Pose::default()));
        let furthest = fit.driven.iter().map(|d| d[0].x).fold(0.0, f64::max);
        assert!(furthest > 1.0, "the corner went only {furthest} m");
        for (frame, driven) in fit.driven.iter().enumerate() {
            assert!(
                workspace.contains(&driven[0]),
                "frame {frame}: {:?}",
                driven[0]
            );
        }
    }

    #[test]
    fn driven_points_hold_still_once_the_cameras_cannot_see_them_move() {
        let (_, fit) = fit_with(&FadingView);
        let last_seen = (BLIND_FROM - 1) as usize;
        let off = (fit.driven[last_seen][0] - truth(BLIND_FROM - 1)).norm();
        assert!(off < 0.003, "frame {last_seen} is {off} m off");
        for (frame, driven) in fit.driven.iter().enumerate().skip(last_seen) {
            assert_eq!(driven, &fit.driven[last_seen], "frame {frame}");
        }
    }
}
