use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::Observations;
use clothfit_cloth::scene::{InitialPose, SceneData};

use crate::apps::{
    Apps, AppsError, EvalOutcome, HistoryEntry, LocalEvaluator, Problem, Progress, Variable,
};

use super::inner_fit::{fit_frames, InnerFit};
use super::pose_estimate::{estimate_pose, symmetric_poses, PoseEstimate, PoseSearchConfig};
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
/// driven points frame by frame (inner fit). The outer error is the sum of the frame errors of
/// the fit cameras; each outer evaluation stops once its partial sum exceeds the incumbent's.
/// `progress` sees every outer evaluation; setting `cancel` stops the fit early with the best
/// result so far.
pub fn fit(
    data: &SceneData,
    config: &FitConfig,
    progress: impl FnMut(&Progress) + Send + 'static,
    cancel: Arc<AtomicBool>,
) -> Result<FitOutcome, FitError> {
    let started = Instant::now();
    let scene = Arc::new(data.scene.clone());
    let observations = Arc::new(Observations::new(data));
    let frames = config.frames.unwrap_or(scene.frames).clamp(1, scene.frames);
    let inner_evaluations = Arc::new(AtomicU64::new(0));

    let (pose, pose_estimate) = match scene.initial {
        InitialPose::Known(pose) => (pose, None),
        InitialPose::Estimate => {
            let estimate = estimate_pose(&scene, &observations, &PoseSearchConfig::default());
            // Frame 0 cannot tell symmetric poses apart; the first frames of motion can.
            let trial_frames = frames.min(POSE_TRIAL_FRAMES);
            let best = symmetric_poses(&scene, &estimate.pose)
                .into_iter()
                .map(|p| {
                    let f = fit_frames(
                        &scene,
                        &observations,
                        &scene.fabric,
                        &p,
                        trial_frames,
                        &config.inner,
                        None,
                        &cancel,
                    );
                    inner_evaluations.fetch_add(f.evaluations, Ordering::Relaxed);
                    (p, f.total_error)
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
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
    let fabric_at = {
        let (base, free) = (scene.fabric, free.clone());
        move |x: &[f64]| {
            let mut fabric = base;
            for (f, v) in free.iter().zip(x) {
                fabric.set(f.param, *v);
            }
            fabric
        }
    };

    if variables.is_empty() {
        let best = fit_frames(
            &scene,
            &observations,
            &scene.fabric,
            &pose,
            frames,
            &config.inner,
            None,
            &cancel,
        );
        return Ok(FitOutcome {
            fabric: scene.fabric,
            pose,
            pose_estimate,
            outer_evaluations: 1,
            abandoned: 0,
            inner_evaluations: inner_evaluations.load(Ordering::Relaxed) + best.evaluations,
            history: Vec::new(),
            wall: started.elapsed(),
            cancelled: cancel.load(Ordering::Relaxed),
            best,
        });
    }

    // The incumbent's error, as the outer search last reported it: a wave's evaluations all
    // see the same bound, so abandonment does not depend on timing.
    let incumbent = Arc::new(AtomicU64::new(f64::INFINITY.to_bits()));
    let best_fit: Arc<Mutex<Option<(Fabric, InnerFit)>>> = Arc::new(Mutex::new(None));
    let abandoned = Arc::new(AtomicU64::new(0));
    let objective = {
        let (scene, observations, inner) = (
            Arc::clone(&scene),
            Arc::clone(&observations),
            config.inner.clone(),
        );
        let (incumbent, best_fit, abandoned) = (
            Arc::clone(&incumbent),
            Arc::clone(&best_fit),
            Arc::clone(&abandoned),
        );
        let (cancel, inner_evaluations) = (Arc::clone(&cancel), Arc::clone(&inner_evaluations));
        let early_abandon = config.early_abandon;
        move |x: &[f64]| {
            if cancel.load(Ordering::Relaxed) {
                return EvalOutcome::failed("cancelled");
            }
            let fabric = fabric_at(x);
            let bound = early_abandon.then(|| f64::from_bits(incumbent.load(Ordering::Relaxed)));
            let fit = fit_frames(
                &scene,
                &observations,
                &fabric,
                &pose,
                frames,
                &inner,
                bound,
                &cancel,
            );
            inner_evaluations.fetch_add(fit.evaluations, Ordering::Relaxed);
            if let Some(reason) = &fit.failure {
                return EvalOutcome::failed(reason.clone());
            }
            if fit.abandoned_at.is_some() {
                abandoned.fetch_add(1, Ordering::Relaxed);
                return EvalOutcome::Value(fit.total_error);
            }
            let total = fit.total_error;
            let mut best = best_fit.lock().unwrap_or_else(|p| p.into_inner());
            if best.as_ref().is_none_or(|(_, b)| total < b.total_error) {
                *best = Some((fabric, fit));
            }
            EvalOutcome::Value(total)
        }
    };
    let evaluator = LocalEvaluator::new(config.threads.max(1), objective)?;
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
    let result = futures::executor::block_on(search.run(&evaluator));
    let taken = best_fit.lock().unwrap_or_else(|p| p.into_inner()).take();
    let Some((fabric, best)) = taken else {
        let reason = match result {
            Err(e) => e.to_string(),
            Ok(r) => r
                .failures
                .first()
                .map_or("no evaluation completed".into(), |f| f.reason.clone()),
        };
        return Err(FitError::NoCompleteFit { reason });
    };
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
        abandoned: abandoned.load(Ordering::Relaxed),
        inner_evaluations: inner_evaluations.load(Ordering::Relaxed),
        history,
        wall: started.elapsed(),
        cancelled: cancel.load(Ordering::Relaxed),
    })
}
