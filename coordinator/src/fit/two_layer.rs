use std::future::Future;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::Observations;
use clothfit_cloth::scene::{InitialPose, Scene, SceneData};

use crate::apps::{
    Apps, AppsError, EvalOutcome, Evaluator, HistoryEntry, Problem, Progress, Variable,
};

use super::inner_fit::{replay, InnerFit};
use super::pose_estimate::{estimate_pose, symmetric_poses, PoseEstimate, PoseSearchConfig};
use super::trial::{LocalTrials, Trial, TrialOutcome, TrialRunner};
use super::FitConfig;

/// Frames the inner fit runs to choose between poses that frame 0 cannot tell apart.
const POSE_TRIAL_FRAMES: u32 = 10;

/// Why a fit failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FitError {
    #[error("the outer search failed: {0}")]
    Outer(#[from] AppsError),
    #[error("no fabric candidate could be simulated through the scene: {reason}")]
    NoCompleteFit { reason: String },
}

/// The result of a two-layer fit.
#[derive(Clone, Debug)]
pub struct FitOutcome {
    pub fabric: Fabric,
    pub pose: Pose,
    /// The pose search, when the scene asked for one.
    pub pose_estimate: Option<PoseEstimate>,
    /// The inner fit of the best fabric: driven motion, cloth positions, per-frame errors.
    pub best: InnerFit,
    /// Outer evaluations (whole inner fits, abandoned ones included).
    pub outer_evaluations: u64,
    /// Outer evaluations stopped early by the incumbent's bound.
    pub abandoned: u64,
    /// One-frame simulations over the whole fit.
    pub inner_evaluations: u64,
    /// Best outer error against evaluations and time.
    pub history: Vec<HistoryEntry>,
    pub wall: Duration,
    /// True when the fit was cancelled and this is the best found until then.
    pub cancelled: bool,
}

/// Fits the scene's free fabric parameters (outer pattern search) and, for each candidate, the
/// driven points frame by frame (inner fit, a [`Trial`] run by `runner`). The outer error is
/// the sum of the frame errors of the fit cameras; each outer evaluation stops once its
/// partial sum exceeds the incumbent's. `progress` sees every outer evaluation; setting
/// `cancel` stops the fit early with the best result so far.
pub fn fit(
    data: &SceneData,
    config: &FitConfig,
    runner: &impl TrialRunner,
    progress: impl FnMut(&Progress) + Send + 'static,
    cancel: Arc<AtomicBool>,
) -> Result<FitOutcome, FitError> {
    futures::executor::block_on(fit_async(data, config, runner, progress, cancel))
}

/// [`fit`] with its trials on `config.threads` local threads.
pub fn fit_local(
    data: &SceneData,
    config: &FitConfig,
    progress: impl FnMut(&Progress) + Send + 'static,
    cancel: Arc<AtomicBool>,
) -> Result<FitOutcome, FitError> {
    let runner = LocalTrials::new(
        config.threads.max(1),
        Arc::new(data.scene.clone()),
        Arc::new(Observations::new(data)),
        config.inner.clone(),
        Arc::clone(&cancel),
    )?;
    fit(data, config, &runner, progress, cancel)
}

async fn fit_async(
    data: &SceneData,
    config: &FitConfig,
    runner: &impl TrialRunner,
    progress: impl FnMut(&Progress) + Send + 'static,
    cancel: Arc<AtomicBool>,
) -> Result<FitOutcome, FitError> {
    let started = Instant::now();
    let scene = &data.scene;
    let observations = Arc::new(Observations::new(data));
    let frames = config.frames.unwrap_or(scene.frames).clamp(1, scene.frames);
    let mut inner_evaluations = 0;

    let (pose, pose_estimate) = match scene.initial {
        InitialPose::Known(pose) => (pose, None),
        InitialPose::Estimate => {
            let estimate = estimate_pose(scene, &observations, &PoseSearchConfig::default());
            // Frame 0 cannot tell symmetric poses apart; the first frames of motion can.
            let candidates = symmetric_poses(scene, &estimate.pose);
            let trials = candidates.iter().map(|p| {
                runner.run(Trial {
                    fabric: scene.fabric,
                    pose: *p,
                    frames: frames.min(POSE_TRIAL_FRAMES),
                    abandon_above: None,
                })
            });
            let outcomes = futures::future::join_all(trials).await;
            inner_evaluations += outcomes.iter().map(|o| o.evaluations).sum::<u64>();
            let best = candidates
                .into_iter()
                .zip(&outcomes)
                .min_by(|a, b| a.1.total_error.total_cmp(&b.1.total_error))
                .map_or(estimate.pose, |(p, _)| p);
            (best, Some(estimate))
        }
    };

    let free = scene.free.clone();
    let variables: Vec<Variable> = free
        .iter()
        .map(|f| {
            let v = if f.log {
                Variable::log10(f.min, f.max)
            } else {
                Variable::linear(f.min, f.max)
            };
            v.with_start(scene.fabric.get(f.param).clamp(f.min, f.max))
        })
        .collect();
    let fabric_at = |x: &[f64]| fabric_at(scene, x);

    if variables.is_empty() {
        let outcome = runner
            .run(Trial {
                fabric: scene.fabric,
                pose,
                frames,
                abandon_above: None,
            })
            .await;
        if let Some(reason) = outcome.failure.clone() {
            return Err(FitError::NoCompleteFit { reason });
        }
        inner_evaluations += outcome.evaluations;
        let best = complete(scene, &observations, &scene.fabric, &pose, outcome)?;
        return Ok(FitOutcome {
            fabric: scene.fabric,
            pose,
            pose_estimate,
            outer_evaluations: 1,
            abandoned: 0,
            inner_evaluations,
            history: Vec::new(),
            wall: started.elapsed(),
            cancelled: cancel.load(Ordering::Relaxed),
            best,
        });
    }

    // The incumbent's error, as the outer search last reported it: a wave's evaluations all
    // see the same bound, so abandonment does not depend on timing.
    let incumbent = Arc::new(AtomicU64::new(f64::INFINITY.to_bits()));
    let objective = OuterObjective {
        runner,
        fabric_at: &fabric_at,
        pose,
        frames,
        early_abandon: config.early_abandon,
        incumbent: Arc::clone(&incumbent),
        cancel: Arc::clone(&cancel),
        tally: Mutex::new(Tally::default()),
    };
    let mut progress = progress;
    let mut search = Apps::new(Problem::new(variables)?, config.outer.clone())?.with_progress({
        let incumbent = Arc::clone(&incumbent);
        move |p: &Progress| {
            if let Some(best) = p.best_value {
                incumbent.store(best.to_bits(), Ordering::Relaxed);
            }
            progress(p);
        }
    });
    let result = search.run(&objective).await;
    let tally = objective
        .tally
        .into_inner()
        .unwrap_or_else(|p| p.into_inner());
    let Some((fabric, outcome)) = tally.best else {
        let reason = match result {
            Err(e) => e.to_string(),
            Ok(r) => r
                .failures
                .first()
                .map_or("no evaluation completed".into(), |f| f.reason.clone()),
        };
        return Err(FitError::NoCompleteFit { reason });
    };
    let best = complete(scene, &observations, &fabric, &pose, outcome)?;
    let (outer_evaluations, history) = match &result {
        Ok(r) => (r.evaluations, r.history.clone()),
        Err(_) => (0, Vec::new()),
    };
    Ok(FitOutcome {
        fabric,
        pose,
        pose_estimate,
        best,
        outer_evaluations,
        abandoned: tally.abandoned,
        inner_evaluations: inner_evaluations + tally.inner_evaluations,
        history,
        wall: started.elapsed(),
        cancelled: cancel.load(Ordering::Relaxed),
    })
}

/// The scene's fabric with its free parameters set to `x` (in the order of `scene.free`).
pub fn fabric_at(scene: &Scene, x: &[f64]) -> Fabric {
    let mut fabric = scene.fabric;
    for (f, v) in scene.free.iter().zip(x) {
        fabric.set(f.param, *v);
    }
    fabric
}

/// The best trial's inner fit with its cloth positions, replayed from its driven motion.
fn complete(
    scene: &Scene,
    observations: &Arc<Observations>,
    fabric: &Fabric,
    pose: &Pose,
    outcome: TrialOutcome,
) -> Result<InnerFit, FitError> {
    let positions = replay(scene, observations, fabric, pose, &outcome.driven)
        .map_err(|reason| FitError::NoCompleteFit { reason })?;
    Ok(InnerFit {
        total_error: outcome.total_error,
        frame_errors: outcome.frame_errors,
        driven: outcome.driven,
        positions,
        evaluations: outcome.evaluations,
        abandoned_at: outcome.abandoned_at,
        failure: outcome.failure,
    })
}

/// What the outer evaluations have found, beside the search's own record.
#[derive(Default)]
struct Tally {
    best: Option<(Fabric, TrialOutcome)>,
    abandoned: u64,
    inner_evaluations: u64,
}

/// The outer objective: a fabric's error is its trial's total error.
struct OuterObjective<'a, R, F> {
    runner: &'a R,
    fabric_at: &'a F,
    pose: Pose,
    frames: u32,
    early_abandon: bool,
    incumbent: Arc<AtomicU64>,
    cancel: Arc<AtomicBool>,
    tally: Mutex<Tally>,
}

impl<R, F> Evaluator for OuterObjective<'_, R, F>
where
    R: TrialRunner,
    F: Fn(&[f64]) -> Fabric + Sync,
{
    fn evaluate(&self, x: &[f64]) -> impl Future<Output = EvalOutcome> + Send {
        // Read now, when the search asks, not when the trial starts: the bound must not
        // depend on how soon a worker is free.
        let bound = self
            .early_abandon
            .then(|| f64::from_bits(self.incumbent.load(Ordering::Relaxed)));
        let fabric = (self.fabric_at)(x);
        let trial = Trial {
            fabric,
            pose: self.pose,
            frames: self.frames,
            abandon_above: bound,
        };
        async move {
            if self.cancel.load(Ordering::Relaxed) {
                return EvalOutcome::failed("cancelled");
            }
            let outcome = self.runner.run(trial).await;
            let mut tally = self.tally.lock().unwrap_or_else(|p| p.into_inner());
            tally.inner_evaluations += outcome.evaluations;
            if let Some(reason) = &outcome.failure {
                return EvalOutcome::failed(reason.clone());
            }
            let total = outcome.total_error;
            if outcome.abandoned_at.is_some() {
                tally.abandoned += 1;
                return EvalOutcome::Value(total);
            }
            if tally
                .best
                .as_ref()
                .is_none_or(|(_, b)| total < b.total_error)
            {
                tally.best = Some((fabric, outcome));
            }
            EvalOutcome::Value(total)
        }
    }
}
