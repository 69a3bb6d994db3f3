use std::future::Future;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use clothfit_cloth::camera::Camera;
use clothfit_cloth::dynamics::ClothState;
use clothfit_cloth::geometry::Aabb;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::{FrameEvaluator, FrameScorer, Observations};
use clothfit_cloth::scene::Scene;

use crate::apps::{
    Apps, AppsConfig, EvalOutcome, Evaluator, Incumbent, Problem, Progress, Variable,
};

use super::frame_step::{FrameStep, FrameStepper, LocalSteps, StartState, StepValue};
use super::step_memo::{Memoised, StepMemo};
use super::trial::Trial;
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

/// Fits the driven points frame by frame for the trial's fabric, on the calling thread: each
/// frame is a pattern search over the driven positions (3 values per point) started from the
/// previous frame's state, around the position its motion predicts (or its guide gives). Stops
/// early once the running total exceeds the trial's `abandon_above`, or when `cancel` is set.
/// With `memo` (of this scene's steps) and `config.memo`, steps another trial ran are
/// answered from it.
pub fn fit_frames(
    scene: &Scene,
    observations: &Arc<Observations>,
    trial: &Trial,
    config: &InnerConfig,
    memo: Option<&StepMemo>,
    cancel: &AtomicBool,
) -> InnerFit {
    let scene = trial.simulated(scene);
    let steps = LocalSteps::from(trial.evaluator(&scene, observations));
    futures::executor::block_on(fit_frames_memoised(
        &steps,
        memo,
        &scene,
        observations,
        trial,
        config,
        cancel,
    ))
}

/// [`fit_frames_with`], its steps answered from `memo` where it knows them, when there is one
/// and `config.memo` and `config.cache` are on (without the cache nothing is answered from
/// memory, so that it measures what caching saves).
pub async fn fit_frames_memoised(
    steps: &impl FrameStepper,
    memo: Option<&StepMemo>,
    scene: &Scene,
    observations: &Arc<Observations>,
    trial: &Trial,
    config: &InnerConfig,
    cancel: &AtomicBool,
) -> InnerFit {
    match memo.filter(|_| config.memo && config.cache) {
        Some(memo) => {
            let steps = Memoised::new(memo, trial, steps);
            fit_frames_with(&steps, scene, observations, trial, config, cancel).await
        }
        None => fit_frames_with(steps, scene, observations, trial, config, cancel).await,
    }
}

/// [`fit_frames`] with each frame's trials run by `steps` (made for the trial's pose and
/// fabric, and `scene` as the trial simulates it), which may run them anywhere and several
/// at once; the search folds them in a fixed order, so the fit is the same wherever they run.
///
/// With [`Trial::chains`], one fit per look-ahead weight runs frame by frame beside the
/// others, and after each frame a fit that lost the cloth (frame error above the chains'
/// `lost_error`) goes on from the best one that follows it; the outcome is the best fit,
/// with the simulations of all of them.
pub async fn fit_frames_with(
    steps: &impl FrameStepper,
    scene: &Scene,
    observations: &Arc<Observations>,
    trial: &Trial,
    config: &InnerConfig,
    cancel: &AtomicBool,
) -> InnerFit {
    let Trial {
        pose,
        frames,
        abandon_above,
        lookahead,
        tolerance,
        smoothness,
        ..
    } = *trial;
    let config = InnerConfig {
        tolerance: tolerance.unwrap_or(config.tolerance),
        smoothness: smoothness.unwrap_or(config.smoothness),
        ..config.clone()
    };
    let start = ClothState::at_rest(scene.grid.flat_positions(&pose));
    let rest: Vec<Vec3> = scene
        .driven
        .iter()
        .map(|d| start.positions[d.index])
        .collect();
    let first_error = FrameScorer::shared(Arc::clone(observations))
        .fit_error(0, &start.positions)
        .unwrap_or(f64::INFINITY);
    let first = InnerFit {
        total_error: first_error,
        frame_errors: vec![first_error],
        driven: vec![rest],
        positions: vec![start.positions.clone()],
        evaluations: 0,
        abandoned_at: None,
        failure: None,
    };
    let workspace = Workspace::of(scene, &start.positions);
    let state = StartState::new(start);
    let weights = match &trial.chains {
        Some(chains) => chains.lookaheads.clone(),
        None => vec![lookahead.unwrap_or(config.lookahead)],
    };
    let mut chains: Vec<Chain> = weights
        .iter()
        .map(|&w| Chain {
            fit: first.clone(),
            state: Arc::clone(&state),
            first_step: config.initial_step,
            config: InnerConfig {
                lookahead: w,
                ..config.clone()
            },
        })
        .collect();
    let (mut evaluations, mut rescues) = (0, 0);
    let finish =
        |chains: Vec<Chain>, evaluations: u64, rescues: usize, abandoned_at: Option<u32>| {
            let best = best_chain(chains);
            if let Some(c) = &trial.chains {
                tracing::info!(
                    lookaheads = ?c.lookaheads,
                    kept = best.config.lookahead,
                    rescues,
                    "chains of one inner fit"
                );
            }
            let mut fit = best.fit;
            fit.evaluations = evaluations;
            if abandoned_at.is_some() {
                fit.abandoned_at = abandoned_at;
            }
            fit
        };
    for frame in 1..frames {
        if cancel.load(Ordering::Relaxed) {
            return finish(chains, evaluations, rescues, Some(frame));
        }
        let context = ChainContext {
            steps,
            trial,
            workspace: &workspace,
            frame,
        };
        let advances = chains
            .iter_mut()
            .filter(|c| c.fit.failure.is_none())
            .map(|c| c.advance(&context));
        evaluations += futures::future::join_all(advances)
            .await
            .into_iter()
            .sum::<u64>();
        if let Some(chained) = &trial.chains {
            rescues += rescue(&mut chains, frame, chained.lost_error);
        }
        if chains.iter().all(|c| c.fit.failure.is_some()) {
            return finish(chains, evaluations, rescues, None);
        }
        let lowest = chains
            .iter()
            .map(|c| c.fit.total_error)
            .fold(f64::INFINITY, f64::min);
        if abandon_above.is_some_and(|bound| lowest > bound) && frame + 1 < frames {
            return finish(chains, evaluations, rescues, Some(frame));
        }
    }
    finish(chains, evaluations, rescues, None)
}

/// One frame-by-frame fit in progress: what it found so far, the state it stands in and its
/// settings (its own look-ahead weight).
struct Chain {
    fit: InnerFit,
    state: Arc<StartState>,
    first_step: f64,
    config: InnerConfig,
}

/// What every chain of one fit shares for one frame.
struct ChainContext<'a, S> {
    steps: &'a S,
    trial: &'a Trial,
    workspace: &'a Workspace<'a>,
    frame: u32,
}

impl Chain {
    /// Fits `context.frame` and steps to it, or sets `fit.failure`; returns the simulations
    /// run.
    async fn advance<S: FrameStepper>(&mut self, context: &ChainContext<'_, S>) -> u64 {
        let ChainContext {
            steps,
            trial,
            workspace,
            frame,
        } = *context;
        let config = &self.config;
        let fit = &mut self.fit;
        let last = &fit.driven[fit.driven.len() - 1];
        let inside: Vec<bool> = last.iter().map(|p| workspace.contains(p)).collect();
        let guided = trial
            .guide
            .as_ref()
            .and_then(|g| g.get(frame as usize))
            .filter(|g| g.len() == last.len());
        let mut predicted = match guided {
            Some(g) => g.clone(),
            None => predict(&fit.driven, config.warm_start),
        };
        if !workspace.keeps(&inside, &predicted) {
            predicted.clone_from(last);
        }
        let outcome = fit_one_frame(
            steps,
            frame,
            &self.state,
            &predicted,
            &fit.driven,
            FrameContext {
                lookahead: frame + 1 < trial.frames,
                workspace,
                inside: &inside,
                first_step: if guided.is_some() {
                    config.guided_step
                } else {
                    self.first_step
                },
            },
            config,
        )
        .await;
        let mut evaluations = outcome.evaluations;
        let fail = |fit: &mut InnerFit, reason: String| {
            fit.failure = Some(format!("frame {frame}: {reason}"));
            fit.total_error = f64::INFINITY;
        };
        let kept = outcome.reached.filter(|_| !outcome.blind);
        let Some((mut targets, _search_value)) = outcome.best else {
            fail(fit, outcome.reason);
            return evaluations;
        };
        if config.adaptive_step {
            self.first_step = next_first_step(&predicted, &targets, config);
        }
        if outcome.blind {
            // No trial changed what the cameras see (the simulated cloth is out of their
            // view): the prediction would coast on, ever faster, so the points stay put.
            tracing::debug!(frame, "the cameras cannot see the driven points move");
            targets.clone_from(&fit.driven[fit.driven.len() - 1]);
        }
        // The winner's end state: its step's, when that ran here; else the winner runs again
        // (a worker keeps the states it reaches for the next frame's steps, and a memo holds
        // values, not states). The search's value may include the smoothness and look-ahead
        // terms; the frame's error is the fit error alone.
        let (error, reached) = match kept {
            Some(kept) => kept,
            None => {
                let rerun = steps
                    .step(FrameStep {
                        frame,
                        start: Arc::clone(&self.state),
                        targets: targets.clone(),
                        lookahead: None,
                        lookahead_bound: None,
                        keep_state: true,
                    })
                    .await;
                match rerun {
                    Ok(StepValue {
                        error,
                        reached: Some(reached),
                        ..
                    }) => {
                        evaluations += 1;
                        (error, reached)
                    }
                    Ok(_) => {
                        fail(fit, "the step sent no state back".to_string());
                        return evaluations;
                    }
                    Err(e) => {
                        fail(fit, e);
                        return evaluations;
                    }
                }
            }
        };
        fit.positions.push(reached.positions.clone());
        self.state = StartState::new(reached);
        fit.total_error += error;
        fit.frame_errors.push(error);
        fit.driven.push(targets);
        evaluations
    }

    /// Whether it has fitted `frame` within `lost_error`.
    fn follows(&self, frame: u32, lost_error: f64) -> bool {
        self.fit.failure.is_none()
            && self
                .fit
                .frame_errors
                .get(frame as usize)
                .is_some_and(|&e| e <= lost_error)
    }
}

/// After `frame`, every chain that did not follow the cloth through it (or failed) goes on
/// from the one with the lowest total error among those that did, keeping its own settings.
/// None follows: each goes on as it is. Returns how many went on from another.
fn rescue(chains: &mut [Chain], frame: u32, lost_error: f64) -> usize {
    let Some(donor) = (0..chains.len())
        .filter(|&k| chains[k].follows(frame, lost_error))
        .min_by(|&a, &b| {
            chains[a]
                .fit
                .total_error
                .total_cmp(&chains[b].fit.total_error)
        })
    else {
        return 0;
    };
    let mut rescued = 0;
    for k in 0..chains.len() {
        if chains[k].follows(frame, lost_error) {
            continue;
        }
        tracing::debug!(
            frame,
            lost = chains[k].config.lookahead,
            from = chains[donor].config.lookahead,
            "a chain that lost the cloth goes on from one that follows it"
        );
        let from = &chains[donor];
        let (fit, state, first_step) = (from.fit.clone(), Arc::clone(&from.state), from.first_step);
        let chain = &mut chains[k];
        (chain.fit, chain.state, chain.first_step) = (fit, state, first_step);
        rescued += 1;
    }
    rescued
}

/// The chain with the lowest total error, failed ones last (the first of equals).
fn best_chain(chains: Vec<Chain>) -> Chain {
    let key = |c: &Chain| ranking_error(&c.fit.failure, c.fit.total_error);
    chains
        .into_iter()
        .min_by(|a, b| key(a).total_cmp(&key(b)))
        .expect("a fit has at least one chain")
}

/// A fit's total error as fits are ranked: a failed fit or a NaN total counts as infinite.
pub(super) fn ranking_error(failure: &Option<String>, total_error: f64) -> f64 {
    if failure.is_some() || total_error.is_nan() {
        f64::INFINITY
    } else {
        total_error
    }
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
    let evaluator = FrameEvaluator::new(scene, fabric, pose, Arc::clone(observations));
    replay_with(evaluator, scene, pose, driven)
}

/// [`replay`] with `evaluator`, made for `scene`'s fabric and `pose` (with or without the
/// tracks, as the fit that found `driven` simulated).
pub fn replay_with(
    evaluator: FrameEvaluator,
    scene: &Scene,
    pose: &Pose,
    driven: &[Vec<Vec3>],
) -> Result<Vec<Vec<Vec3>>, String> {
    let mut positions = vec![scene.grid.flat_positions(pose)];
    replay_each(evaluator, scene, pose, driven, |state, _| {
        positions.push(state.positions.clone());
    })?;
    Ok(positions)
}

/// The fit error of every frame after the first when `driven` moves the driven points from
/// `pose`, as `evaluator` scores them: a fit's frame errors by another measure.
pub fn replay_errors(
    evaluator: FrameEvaluator,
    scene: &Scene,
    pose: &Pose,
    driven: &[Vec<Vec3>],
) -> Result<Vec<f64>, String> {
    let mut errors = Vec::with_capacity(driven.len());
    replay_each(evaluator, scene, pose, driven, |_, error| {
        errors.push(error)
    })?;
    Ok(errors)
}

/// Simulates `driven` from the resting cloth in `pose`, handing each frame's state and fit
/// error to `visit`.
fn replay_each(
    mut evaluator: FrameEvaluator,
    scene: &Scene,
    pose: &Pose,
    driven: &[Vec<Vec3>],
    mut visit: impl FnMut(&ClothState, f64),
) -> Result<(), String> {
    let mut state = ClothState::at_rest(scene.grid.flat_positions(pose));
    for (frame, targets) in (1..).zip(driven.iter().skip(1)) {
        let error = evaluator
            .evaluate(frame, &state, targets)
            .map_err(|e| format!("replaying frame {frame}: {e}"))?;
        state = evaluator.state().clone();
        visit(&state, error);
    }
    Ok(())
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
    /// The search's first step, m.
    first_step: f64,
}

struct FrameOutcome {
    best: Option<(Vec<Vec3>, f64)>,
    /// The best trial's own error and reached state, when its step returned the state.
    reached: Option<(f64, ClothState)>,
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
        reached: None,
        evaluations: 0,
        blind: false,
        reason,
    };
    let apps = AppsConfig {
        initial_step: context.first_step / range,
        step_tolerance: config.tolerance / range,
        max_evaluations: Some(config.max_evaluations),
        deterministic: true,
        max_concurrent: config.wave,
        cache: config.cache,
        ..AppsConfig::default()
    };
    // The search's best value bounds the look-aheads, so that which are skipped does not
    // depend on timing.
    let incumbent = Incumbent::new();
    let reported = incumbent.clone();
    let search = match Problem::new(variables).and_then(|p| Apps::new(p, apps)) {
        Ok(s) => s.with_progress(move |p: &Progress| reported.record(p)),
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
        incumbent,
        seen: Mutex::new((f64::INFINITY, f64::NEG_INFINITY, 0)),
        simulations: AtomicU64::new(0),
        reached: Mutex::new(Vec::new()),
    };
    let mut search = search;
    match search.run(&objective).await {
        Ok(r) => FrameOutcome {
            reached: objective.reached_at(&to_points(&r.best_x)),
            best: Some((to_points(&r.best_x), r.best_value)),
            evaluations: objective.simulations.load(Ordering::Relaxed),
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
    /// The search's best value: a trial whose own frame scores at least this cannot win, so
    /// its look-ahead is skipped and the frame's error stands as its value.
    incumbent: Incumbent,
    /// The lowest and highest silhouette terms of complete trials so far, and how many.
    seen: Mutex<(f64, f64, u64)>,
    /// One-frame simulations run.
    simulations: AtomicU64,
    /// The targets ([`target_bits`]), own error and reached state of each trial whose step
    /// returned its state.
    reached: Mutex<Vec<(Vec<u64>, f64, ClothState)>>,
}

impl<S> FrameObjective<'_, S> {
    fn record(&self, silhouettes: f64) {
        let mut seen = self.seen.lock().unwrap_or_else(|p| p.into_inner());
        let (low, high, count) = &mut *seen;
        *low = low.min(silhouettes);
        *high = high.max(silhouettes);
        *count += 1;
    }

    /// The own error and reached state of the trial at `targets`, to the bit, when its step
    /// returned its state.
    fn reached_at(&self, targets: &[Vec3]) -> Option<(f64, ClothState)> {
        let wanted = target_bits(targets);
        let mut reached = self.reached.lock().unwrap_or_else(|p| p.into_inner());
        let k = reached.iter().position(|(at, _, _)| *at == wanted)?;
        let (_, error, state) = reached.swap_remove(k);
        Some((error, state))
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
        // Read now, when the search asks: the bound must not depend on how soon a worker is
        // free. Only values that cannot succeed are cut short, so the search is unchanged.
        let lookahead_bound = next
            .is_some()
            .then(|| self.incumbent.value())
            .filter(|bound| bound.is_finite());
        let at = target_bits(&targets);
        let step = self.workspace.keeps(self.inside, &targets).then(|| {
            self.steps.step(FrameStep {
                frame: self.frame,
                start: Arc::clone(self.start),
                targets,
                lookahead: next,
                lookahead_bound,
                keep_state: false,
            })
        });
        let (smoothness, lookahead) = (self.smoothness, self.lookahead);
        async move {
            let Some(step) = step else {
                return EvalOutcome::failed("a driven point would leave the workspace");
            };
            let mut value = match step.await {
                Ok(v) => v,
                Err(reason) => return EvalOutcome::failed(reason),
            };
            if let Some(state) = value.reached.take() {
                let mut reached = self.reached.lock().unwrap_or_else(|p| p.into_inner());
                reached.push((at, value.error, state));
            }
            let mut silhouettes = value.error;
            self.simulations
                .fetch_add(u64::from(value.simulated), Ordering::Relaxed);
            match value.lookahead_error {
                Some(next_error) => {
                    silhouettes += lookahead * next_error;
                    self.record(silhouettes);
                }
                // Skipped or not asked for: complete only without a look-ahead term.
                None if lookahead == 0.0 => self.record(silhouettes),
                None => {}
            }
            EvalOutcome::Value(match acceleration {
                Some(acc) => silhouettes + smoothness * acc,
                None => silhouettes,
            })
        }
    }
}

/// Every coordinate of `targets` as its bits, so that trials match to the bit (a target of
/// −0 is not the step of a target of +0).
fn target_bits(targets: &[Vec3]) -> Vec<u64> {
    targets.iter().flatten().map(|c| c.to_bits()).collect()
}

/// The first step of the next frame's search: twice how far this frame's search moved the
/// points from their prediction, within [2 × tolerance, `initial_step`]. A motion the
/// prediction follows needs only the fine steps; a turn of the hand gets the full first step
/// back a frame later.
fn next_first_step(predicted: &[Vec3], found: &[Vec3], config: &InnerConfig) -> f64 {
    let moved = predicted
        .iter()
        .zip(found)
        .map(|(p, q)| (p - q).amax())
        .fold(0.0, f64::max);
    (2.0 * moved).clamp(
        2.0 * config.tolerance,
        config.initial_step.max(2.0 * config.tolerance),
    )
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
    use clothfit_cloth::scene::SceneData;

    use super::super::{Chains, StepValue};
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

    /// A stub's value of `step`: `error` of its frame's targets and of its look-ahead's.
    fn scored(
        step: FrameStep,
        error: impl Fn(u32, &[Vec3]) -> f64,
    ) -> std::future::Ready<Result<StepValue, String>> {
        std::future::ready(Ok(StepValue::ran(
            error(step.frame, &step.targets),
            step.lookahead.map(|next| error(step.frame + 1, &next)),
            step.keep_state.then(|| step.start.state.clone()),
        )))
    }

    impl FrameStepper for FadingView {
        fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
            scored(step, error)
        }
    }

    /// Every frame scores better the further the corner goes along +x.
    struct Lure;

    impl FrameStepper for Lure {
        fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
            scored(step, |_, at| libm::exp(-at[0].x))
        }
    }

    /// Every frame scores the corner's squared distance from where the motion puts it.
    struct Follow(fn(u32) -> Vec3);

    /// A steady motion, which the constant-velocity prediction follows exactly.
    const GLIDE: Follow = Follow(truth);

    /// The corner swings to and fro, so that a prediction from the last frames overshoots
    /// every turn.
    fn swing(frame: u32) -> Vec3 {
        let t = 0.4 * f64::from(frame);
        Vec3::new(0.3 * libm::sin(t), 0.1 * (1.0 - libm::cos(t)), 0.0)
    }

    impl FrameStepper for Follow {
        fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
            scored(step, |frame, at| (at[0] - (self.0)(frame)).norm_squared())
        }
    }

    /// Sees the corner as [`GLIDE`] does up to frame `BLIND_FROM`, and after that its x and z
    /// alone, with its height only as a faint lure upwards.
    struct FaintHeight;

    impl FrameStepper for FaintHeight {
        fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
            let error = |frame: u32, at: &[Vec3]| {
                let off = at[0] - truth(frame);
                if frame < BLIND_FROM {
                    off.norm_squared()
                } else {
                    off.x * off.x + off.z * off.z + 0.01 * libm::exp(-at[0].y)
                }
            };
            scored(step, error)
        }
    }

    /// Asks for every look-ahead, whatever bound the search sets.
    struct EveryLookahead(LocalSteps);

    impl FrameStepper for EveryLookahead {
        fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
            self.0.step(FrameStep {
                lookahead_bound: None,
                ..step
            })
        }
    }

    /// Runs a `frames`-frame inner fit of `data` with `steps`.
    fn fit_data(
        steps: &impl FrameStepper,
        data: &SceneData,
        frames: u32,
        config: &InnerConfig,
    ) -> InnerFit {
        let trial = Trial::new(data.scene.fabric, Pose::default(), frames);
        fit_trial(steps, data, &trial, config)
    }

    /// Runs `trial`'s inner fit of `data` with `steps`.
    fn fit_trial(
        steps: &impl FrameStepper,
        data: &SceneData,
        trial: &Trial,
        config: &InnerConfig,
    ) -> InnerFit {
        let fit = futures::executor::block_on(fit_frames_with(
            steps,
            &data.scene,
            &Arc::new(Observations::new(data)),
            trial,
            config,
            &AtomicBool::new(false),
        ));
        assert!(fit.failure.is_none(), "{:?}", fit.failure);
        fit
    }

    /// Runs a 20-frame inner fit of a small lift-corner scene with `steps`.
    fn fit_with(steps: &impl FrameStepper, config: &InnerConfig) -> (Scene, InnerFit) {
        let frames = 20;
        let data = super::super::small_lift_corner(frames);
        let fit = fit_data(steps, &data, frames, config);
        (data.scene, fit)
    }

    #[test]
    fn driven_points_do_not_leave_the_workspace() {
        let (scene, fit) = fit_with(&Lure, &InnerConfig::default());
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
        let (_, fit) = fit_with(&FadingView, &InnerConfig::default());
        let last_seen = (BLIND_FROM - 1) as usize;
        let off = (fit.driven[last_seen][0] - truth(BLIND_FROM - 1)).norm();
        assert!(off < 0.003, "frame {last_seen} is {off} m off");
        for (frame, driven) in fit.driven.iter().enumerate().skip(last_seen) {
            assert_eq!(driven, &fit.driven[last_seen], "frame {frame}");
        }
    }

    fn assert_fewer_simulations(with: &InnerFit, without: &InnerFit, saving: &str) {
        assert!(
            with.evaluations < without.evaluations,
            "{} simulations with {saving}, {} without",
            with.evaluations,
            without.evaluations
        );
    }

    #[test]
    fn skipped_look_aheads_leave_the_fit_unchanged() {
        let frames = 20;
        let data = super::super::small_lift_corner(frames);
        let steps = || {
            let observations = Arc::new(Observations::new(&data));
            LocalSteps::new(
                &data.scene,
                &data.scene.fabric,
                &Pose::default(),
                &observations,
            )
        };
        let config = InnerConfig::default();
        let bounded = fit_data(&steps(), &data, frames, &config);
        let whole = fit_data(&EveryLookahead(steps()), &data, frames, &config);
        assert_eq!(bounded.driven, whole.driven);
        assert_eq!(bounded.frame_errors, whole.frame_errors);
        assert_fewer_simulations(&bounded, &whole, "the look-ahead bound");
    }

    #[test]
    fn a_predicted_motion_skips_the_coarse_steps() {
        let adaptive = InnerConfig {
            adaptive_step: true,
            ..InnerConfig::default()
        };
        let (_, adaptive) = fit_with(&GLIDE, &adaptive);
        let (_, full) = fit_with(&GLIDE, &InnerConfig::default());
        for (frame, driven) in adaptive.driven.iter().enumerate() {
            let off = (driven[0] - truth(frame as u32)).norm();
            assert!(off < 0.003, "frame {frame} is {off} m off");
        }
        assert_fewer_simulations(&adaptive, &full, "the adaptive step");
    }

    #[test]
    fn short_waves_follow_a_swing_with_fewer_simulations() {
        let complete = InnerConfig {
            wave: None,
            ..InnerConfig::default()
        };
        let (_, short) = fit_with(&Follow(swing), &InnerConfig::default());
        let (_, complete) = fit_with(&Follow(swing), &complete);
        // The look-ahead trades a little of each frame's fit for the next one's, so both trail
        // the swing by up to 2–3 cm, and by the same on average.
        let mean_off = |fit: &InnerFit| {
            let offs: Vec<f64> = (0..)
                .zip(&fit.driven)
                .map(|(frame, driven)| (driven[0] - swing(frame)).norm())
                .collect();
            assert!(offs.iter().all(|&off| off < 0.03), "{offs:?}");
            offs.iter().sum::<f64>() / offs.len() as f64
        };
        let (short_off, complete_off) = (mean_off(&short), mean_off(&complete));
        assert!(
            (short_off - complete_off).abs() < 0.001,
            "mean offsets {short_off} and {complete_off} m"
        );
        assert_fewer_simulations(&short, &complete, "waves of two trials");
    }

    #[test]
    fn smoothness_holds_a_point_the_cameras_hardly_see_to_its_steady_motion() {
        let height_off = |smoothness| {
            let config = InnerConfig {
                smoothness,
                ..InnerConfig::default()
            };
            let (_, fit) = fit_with(&FaintHeight, &config);
            (0..)
                .zip(&fit.driven)
                .map(|(frame, driven)| (driven[0].y - truth(frame).y).abs())
                .fold(0.0, f64::max)
        };
        let (free, smooth) = (height_off(0.0), height_off(100.0));
        // The search's steps of 2 mm and more leave the smooth corner a few millimetres off.
        assert!(
            free > 0.5,
            "without smoothness the corner rose only {free} m"
        );
        assert!(smooth < 0.01, "with smoothness the corner rose {smooth} m");
    }

    #[test]
    fn a_guided_search_starts_at_its_guide() {
        let frames = 20;
        let data = super::super::small_lift_corner(frames);
        // Without the look-ahead, whose constant velocity would move each frame's optimum
        // off the swing.
        let config = InnerConfig {
            lookahead: 0.0,
            ..InnerConfig::default()
        };
        // A nearby fabric's motion: a millimetre off the swing.
        let guide = (0..frames)
            .map(|f| vec![swing(f) + Vec3::new(0.001, 0.0, 0.0)])
            .collect();
        let trial = Trial {
            guide: Some(Arc::new(guide)),
            ..Trial::new(data.scene.fabric, Pose::default(), frames)
        };
        let guided = fit_trial(&Follow(swing), &data, &trial, &config);
        let predicted = fit_data(&Follow(swing), &data, frames, &config);
        for (frame, driven) in guided.driven.iter().enumerate() {
            let off = (driven[0] - swing(frame as u32)).norm();
            assert!(off < 0.003, "frame {frame} is {off} m off");
        }
        assert_fewer_simulations(&guided, &predicted, "the guide");
    }

    /// Returns every step's reached state, asked for or not, as steps run here do, and
    /// counts the steps that ask for it.
    struct Offering<S>(S, AtomicU64);

    impl<S: FrameStepper> FrameStepper for Offering<S> {
        fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
            self.1
                .fetch_add(u64::from(step.keep_state), Ordering::Relaxed);
            self.0.step(FrameStep {
                keep_state: true,
                ..step
            })
        }
    }

    /// A frame whose winning trial returned its state is not run again, and the fit is the
    /// same to the bit.
    #[test]
    fn a_winner_whose_state_came_back_is_not_run_again() {
        let frames = 20;
        let data = super::super::small_lift_corner(frames);
        let trial = Trial::new(data.scene.fabric, Pose::default(), frames);
        let config = InnerConfig::default();
        let asked = fit_trial(&Follow(swing), &data, &trial, &config);
        let offering = Offering(Follow(swing), AtomicU64::new(0));
        let offered = fit_trial(&offering, &data, &trial, &config);
        assert_eq!(offering.1.load(Ordering::Relaxed), 0, "no winner ran again");
        assert_eq!(
            asked.evaluations - offered.evaluations,
            u64::from(frames - 1)
        );
        assert_eq!(
            InnerFit {
                evaluations: asked.evaluations,
                ..offered
            },
            asked
        );
    }

    #[test]
    fn a_trials_look_ahead_weight_replaces_the_settings() {
        let frames = 20;
        let data = super::super::small_lift_corner(frames);
        let settings = |lookahead| InnerConfig {
            lookahead,
            ..InnerConfig::default()
        };
        let weighted = |w| Trial {
            lookahead: Some(w),
            ..Trial::new(data.scene.fabric, Pose::default(), frames)
        };
        let fit = |trial: &Trial, config: &InnerConfig| {
            fit_trial(&Follow(swing), &data, trial, config).driven
        };
        let plain = Trial::new(data.scene.fabric, Pose::default(), frames);
        // On the swing, the constant-velocity look-ahead moves each frame's optimum, so the
        // weight shows in the motion found.
        assert_ne!(fit(&plain, &settings(0.0)), fit(&plain, &settings(2.0)));
        for w in [0.0, 2.0] {
            assert_eq!(fit(&weighted(w), &settings(0.5)), fit(&plain, &settings(w)));
        }
    }

    /// Chains of one weight are the fit with that weight (twice the simulations for two);
    /// chains that never lose the cloth, or never follow it, go their own ways and the
    /// better one is kept, with the simulations of both.
    #[test]
    fn chains_that_rescue_none_are_their_separate_fits() {
        let frames = 20;
        let data = super::super::small_lift_corner(frames);
        let config = InnerConfig::default();
        let trial = |lookahead: Option<f64>, chains: Option<Chains>| Trial {
            lookahead,
            chains,
            ..Trial::new(data.scene.fabric, Pose::default(), frames)
        };
        let chained = |lookaheads: &[f64], lost_error| {
            let chains = Chains {
                lookaheads: lookaheads.to_vec(),
                lost_error,
            };
            fit_trial(&Follow(swing), &data, &trial(None, Some(chains)), &config)
        };
        let alone = |w| fit_trial(&Follow(swing), &data, &trial(Some(w), None), &config);
        let (soft, hard) = (alone(0.0), alone(2.0));
        assert_ne!(soft.driven, hard.driven);
        assert_eq!(chained(&[2.0], 1e9), hard);
        let twice = chained(&[2.0, 2.0], 1e9);
        assert_eq!(twice.driven, hard.driven);
        assert_eq!(twice.evaluations, 2 * hard.evaluations);
        let better = if soft.total_error < hard.total_error {
            &soft
        } else {
            &hard
        };
        // Every frame's error is above 0 (the swing is never met exactly) and below 1e9.
        for lost_error in [1e9, 0.0] {
            let both = chained(&[0.0, 2.0], lost_error);
            assert_eq!(both.driven, better.driven, "lost error {lost_error}");
            assert_eq!(both.evaluations, soft.evaluations + hard.evaluations);
        }
    }

    /// A chain that lost the frame, or failed, takes the fit of the best chain that followed
    /// it and keeps its own weight; one that followed keeps its own fit.
    #[test]
    fn a_lost_chain_goes_on_from_the_best_that_follows() {
        let chain = |lookahead: f64, errors: &[f64], failure: Option<&str>| Chain {
            fit: InnerFit {
                total_error: errors.iter().sum(),
                frame_errors: errors.to_vec(),
                driven: vec![vec![Vec3::repeat(lookahead)]; errors.len()],
                positions: Vec::new(),
                evaluations: 0,
                abandoned_at: None,
                failure: failure.map(String::from),
            },
            state: StartState::new(ClothState::at_rest(Vec::new())),
            first_step: lookahead,
            config: InnerConfig {
                lookahead,
                ..InnerConfig::default()
            },
        };
        let mut chains = vec![
            chain(0.5, &[0.0, 0.2, 0.06], None),
            chain(1.0, &[0.0, 0.01, 0.04], None),
            chain(2.0, &[0.0, 0.001, 0.03], None),
            chain(3.0, &[0.0, 0.001], Some("frame 2: diverged")),
        ];
        assert_eq!(rescue(&mut chains, 2, 0.05), 2);
        let fits: Vec<(f64, f64, f64)> = chains
            .iter()
            .map(|c| (c.config.lookahead, c.fit.driven[0][0].x, c.first_step))
            .collect();
        // Chain 2 has the lowest total of those that followed frame 2.
        assert_eq!(
            fits,
            [
                (0.5, 2.0, 2.0),
                (1.0, 1.0, 1.0),
                (2.0, 2.0, 2.0),
                (3.0, 2.0, 2.0)
            ]
        );
        assert!(chains.iter().all(|c| c.fit.failure.is_none()));
        // No chain followed frame 2: each goes on as it was.
        let mut lost = vec![
            chain(0.5, &[0.0, 0.1, 0.2], None),
            chain(1.0, &[0.0, 0.1, 0.3], None),
        ];
        assert_eq!(rescue(&mut lost, 2, 0.05), 0);
        assert_eq!(lost[1].fit.driven[0][0].x, 1.0);
    }

    #[test]
    fn the_first_step_follows_the_last_correction_within_its_bounds() {
        let config = InnerConfig {
            adaptive_step: true,
            ..InnerConfig::default()
        };
        let at = |x: f64| vec![Vec3::new(x, 0.0, 0.0)];
        let step = |moved: f64| next_first_step(&at(0.0), &at(moved), &config);
        assert_eq!(step(0.0), 2.0 * config.tolerance);
        assert_eq!(step(0.003), 0.006);
        assert_eq!(step(-0.003), 0.006);
        assert_eq!(step(0.05), config.initial_step);
    }
}
