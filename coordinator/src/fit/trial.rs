//! One outer evaluation as a unit of work that can run anywhere: here on a thread pool, or on
//! a remote worker.

use std::borrow::Cow;
use std::future::Future;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::{FrameEvaluator, Observations};
use clothfit_cloth::scene::Scene;

use crate::apps::{AppsError, WorkerPool};

use super::frame_step::PooledSteps;
use super::inner_fit::{fit_frames_memoised, InnerFit};
use super::step_memo::StepMemo;
use super::InnerConfig;

/// The inner fit of `fabric` from `pose` over the first `frames` frames.
#[derive(Clone, Debug, PartialEq)]
pub struct Trial {
    pub fabric: Fabric,
    pub pose: Pose,
    pub frames: u32,
    /// Stop once the partial error exceeds this (the incumbent's error).
    pub abandon_above: Option<f64>,
    /// The driven motion a fit of a nearby fabric found, `guide[frame][point]`: each frame it
    /// covers starts its search there, with the shorter `InnerConfig::guided_step`.
    pub guide: Option<Arc<Guide>>,
    /// The weight of each frame search's look-ahead, when not `InnerConfig::lookahead`.
    pub lookahead: Option<f64>,
    /// The step tolerance of each frame search, m, when not `InnerConfig::tolerance`.
    pub tolerance: Option<f64>,
    /// The weight of each frame search's smoothness penalty, when not
    /// `InnerConfig::smoothness`.
    pub smoothness: Option<f64>,
    /// Simulate the scene's cloth with at most this many particles along a side
    /// ([`Scene::coarsened`]); `None`, or a grid no larger already: the scene's own grid.
    pub coarse: Option<u32>,
    /// Run one fit per look-ahead weight beside each other, each lost one going on from one
    /// that follows the cloth (see [`super::fit_frames_with`]); `None`: one fit, with
    /// `lookahead`.
    pub chains: Option<Chains>,
    /// Simulate without the scene's tracks pulling (see `FitConfig::untracked_search`);
    /// `false`: they pull whenever the scene has them.
    pub untracked: bool,
    /// Score without the scene's print (see `FitConfig::print_search`); `false`: it scores
    /// whenever the scene has one.
    pub unprinted: bool,
}

/// The fits of one trial run beside each other, one per look-ahead weight.
#[derive(Clone, Debug, PartialEq)]
pub struct Chains {
    pub lookaheads: Vec<f64>,
    /// A frame error above this is a frame the fit lost.
    pub lost_error: f64,
}

/// Driven positions per frame, `guide[frame][point]`.
pub type Guide = Vec<Vec<Vec3>>;

impl Trial {
    /// The inner fit of `fabric` from `pose` over `frames`, unbounded and unguided.
    pub fn new(fabric: Fabric, pose: Pose, frames: u32) -> Trial {
        Trial {
            fabric,
            pose,
            frames,
            abandon_above: None,
            guide: None,
            lookahead: None,
            tolerance: None,
            smoothness: None,
            coarse: None,
            chains: None,
            untracked: false,
            unprinted: false,
        }
    }

    /// The scene as this trial simulates it.
    pub fn simulated<'a>(&self, scene: &'a Scene) -> Cow<'a, Scene> {
        simulated_scene(scene, self.coarse)
    }

    /// An evaluator of the trial's frames on `simulated` (the scene as [`Trial::simulated`]
    /// gives it): its fabric and pose, pulled by the observations' tracks unless `untracked`,
    /// and scored by their print unless `unprinted`.
    pub fn evaluator(&self, simulated: &Scene, observations: &Arc<Observations>) -> FrameEvaluator {
        let mut evaluator = FrameEvaluator::new(
            simulated,
            &self.fabric,
            &self.pose,
            Arc::clone(observations),
        );
        if self.untracked {
            evaluator = evaluator.without_tracks();
        }
        if self.unprinted {
            evaluator = evaluator.without_print();
        }
        evaluator
    }
}

/// `scene` as a trial whose `coarse` is `coarse` simulates it.
pub fn simulated_scene(scene: &Scene, coarse: Option<u32>) -> Cow<'_, Scene> {
    match coarse.and_then(|side| scene.coarsened(side as usize)) {
        Some(coarse) => Cow::Owned(coarse),
        None => Cow::Borrowed(scene),
    }
}

/// What a trial found: its inner fit without the cloth positions, which replaying the driven
/// motion gives back ([`super::replay`]), so results stay small on the wire.
#[derive(Clone, Debug, PartialEq)]
pub struct TrialOutcome {
    /// Σ frame errors; a lower bound when abandoned, infinite when failed.
    pub total_error: f64,
    pub frame_errors: Vec<f64>,
    /// Driven positions per fitted frame, `driven[frame][point]`.
    pub driven: Vec<Vec<Vec3>>,
    /// One-frame simulations run.
    pub evaluations: u64,
    pub abandoned_at: Option<u32>,
    pub failure: Option<String>,
}

impl TrialOutcome {
    /// A trial that could not run at all.
    pub fn failed(reason: impl Into<String>) -> Self {
        TrialOutcome {
            total_error: f64::INFINITY,
            frame_errors: Vec::new(),
            driven: Vec::new(),
            evaluations: 0,
            abandoned_at: None,
            failure: Some(reason.into()),
        }
    }
}

impl From<InnerFit> for TrialOutcome {
    fn from(fit: InnerFit) -> Self {
        TrialOutcome {
            total_error: fit.total_error,
            frame_errors: fit.frame_errors,
            driven: fit.driven,
            evaluations: fit.evaluations,
            abandoned_at: fit.abandoned_at,
            failure: fit.failure,
        }
    }
}

/// Runs trials of one scene with one inner configuration. Dropping the future abandons the
/// trial.
pub trait TrialRunner: Send + Sync {
    fn run(&self, trial: Trial) -> impl Future<Output = TrialOutcome> + Send;
}

impl<R: TrialRunner> TrialRunner for Arc<R> {
    fn run(&self, trial: Trial) -> impl Future<Output = TrialOutcome> + Send {
        (**self).run(trial)
    }
}

/// Runs trials on a pool of local threads.
#[derive(Clone)]
pub struct LocalTrials {
    pool: WorkerPool,
    scene: Arc<Scene>,
    observations: Arc<Observations>,
    inner: InnerConfig,
    /// The steps its trials ran, which later trials of the same fabric ask again.
    memo: Arc<StepMemo>,
    cancel: Arc<AtomicBool>,
}

impl LocalTrials {
    /// Trials of `scene` on `threads` threads; setting `cancel` stops running ones at their
    /// next frame.
    pub fn new(
        threads: usize,
        scene: Arc<Scene>,
        observations: Arc<Observations>,
        inner: InnerConfig,
        cancel: Arc<AtomicBool>,
    ) -> Result<Self, AppsError> {
        Ok(LocalTrials {
            pool: WorkerPool::new(threads)?,
            scene,
            observations,
            inner,
            memo: Arc::default(),
            cancel,
        })
    }

    /// The threads trials run on.
    pub fn threads(&self) -> usize {
        self.pool.threads()
    }

    /// Runs a trial from the calling thread, its frame steps on the pool's threads (the
    /// calling thread's, when it is one of them and no other is free).
    pub fn run_here(&self, trial: &Trial) -> TrialOutcome {
        let scene = match trial.simulated(&self.scene) {
            Cow::Borrowed(_) => Arc::clone(&self.scene),
            Cow::Owned(coarse) => Arc::new(coarse),
        };
        let steps = {
            let (trial, scene) = (trial.clone(), Arc::clone(&scene));
            let observations = Arc::clone(&self.observations);
            PooledSteps::new(self.pool.clone(), move || {
                trial.evaluator(&scene, &observations)
            })
        };
        let fit = fit_frames_memoised(
            &steps,
            Some(&self.memo),
            &scene,
            &self.observations,
            trial,
            &self.inner,
            &self.cancel,
        );
        futures::executor::block_on(fit).into()
    }
}

impl TrialRunner for LocalTrials {
    fn run(&self, trial: Trial) -> impl Future<Output = TrialOutcome> + Send {
        let this = self.clone();
        let outcome = self.pool.run(move || this.run_here(&trial));
        async move { outcome.await.unwrap_or_else(TrialOutcome::failed) }
    }
}
