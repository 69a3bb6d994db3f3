//! Trials run by the worker pool, checkpointed in the store: a trial a job has already
//! completed (before a restart, say) is answered from the store without running again. A
//! trial goes to one worker whole, or, with `frame_steps`, its inner fit runs here and each
//! frame's trials go through the pool one step at a time.

use std::future::Future;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use clothfit_cloth::pipeline::Observations;
use clothfit_cloth::scene::Scene;
use clothfit_proto as pb;
use tokio::sync::Semaphore;
use tracing::warn;

use crate::fit::{
    fit_frames_memoised, FrameStep, FrameStepper, InnerConfig, StepMemo, StepValue, Trial,
    TrialOutcome, TrialRunner,
};

use super::dispatch::Dispatcher;
use super::store::Store;
use super::wire;

/// How often a waiting trial looks at its job's cancel flag.
const CANCEL_POLL: Duration = Duration::from_millis(100);

/// The trials of one job.
pub struct RemoteTrials {
    pub pool: Dispatcher,
    pub store: Arc<Store>,
    pub job: String,
    pub scene_id: String,
    pub inner: pb::InnerSettings,
    /// Run inner fits here, their frame steps on the workers.
    pub frame_steps: Option<FrameSteps>,
    pub driven_points: usize,
    pub cancel: Arc<AtomicBool>,
    /// The job's queue slots (`--max-queued`): a trial waits here while the job has that many
    /// candidates queued.
    pub room: Arc<Semaphore>,
    pub next_id: AtomicU64,
    /// Trials answered from the checkpoint.
    pub replayed: AtomicU64,
}

/// What running inner fits on the coordinator needs.
pub struct FrameSteps {
    pub scene: Arc<Scene>,
    pub observations: Arc<Observations>,
    pub inner: InnerConfig,
    /// The steps the job's trials ran, which later trials of the same fabric ask again.
    pub memo: StepMemo,
}

impl RemoteTrials {
    /// Sends one request (one candidate) through the pool; `None` once the job is cancelled.
    async fn dispatch(&self, request: pb::EvaluateRequest) -> Option<pb::CandidateResult> {
        let cancelled = || async {
            while !self.cancel.load(Ordering::Relaxed) {
                tokio::time::sleep(CANCEL_POLL).await;
            }
        };
        let submission = tokio::select! {
            s = self.pool.submit_within(&self.job, request, &self.room) => s,
            () = cancelled() => return None,
        };
        tokio::select! {
            r = submission.result() => r,
            () = cancelled() => None,
        }
    }

    /// The trial's inner fit run here, its steps on the workers; `None` when a step was lost
    /// to the job's cancellation or the pool's shutdown.
    async fn run_in_steps(&self, trial: &Trial, steps: &FrameSteps) -> Option<pb::CandidateResult> {
        let scene = trial.simulated(&steps.scene);
        let stepper = RemoteSteps {
            trials: self,
            fabric: pb::Fabric::from(&trial.fabric),
            pose: pb::Pose::from(&trial.pose),
            coarse: trial.coarse,
            untracked: trial.untracked,
            unprinted: trial.unprinted,
            particles: scene.grid.len(),
            lost: AtomicBool::new(false),
        };
        let fit = fit_frames_memoised(
            &stepper,
            Some(&steps.memo),
            &scene,
            &steps.observations,
            trial,
            &steps.inner,
            &self.cancel,
        )
        .await;
        (!stepper.lost.load(Ordering::Relaxed))
            .then(|| wire::candidate_result(0, &TrialOutcome::from(fit)))
    }

    async fn run_whole(&self, trial: &Trial) -> Option<pb::CandidateResult> {
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        self.dispatch(pb::EvaluateRequest {
            scene_id: self.scene_id.clone(),
            inner: Some(self.inner),
            candidates: vec![wire::candidate(id, trial)],
        })
        .await
    }
}

/// One outer candidate's frame steps, each a candidate of its own in the pool.
struct RemoteSteps<'a> {
    trials: &'a RemoteTrials,
    fabric: pb::Fabric,
    pose: pb::Pose,
    /// The trial's `coarse`, which each step carries.
    coarse: Option<u32>,
    /// The trial's `untracked` and `unprinted`, which each step carries.
    untracked: bool,
    unprinted: bool,
    particles: usize,
    /// Set when a step got no answer: the fit's outcome is then not the trial's.
    lost: AtomicBool,
}

impl FrameStepper for RemoteSteps<'_> {
    fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
        let id = self.trials.next_id.fetch_add(1, Ordering::Relaxed);
        let keep_state = step.keep_state;
        let request = pb::EvaluateRequest {
            scene_id: self.trials.scene_id.clone(),
            inner: Some(self.trials.inner),
            candidates: vec![wire::step_candidate(
                id,
                &self.fabric,
                &self.pose,
                self.coarse,
                (self.untracked, self.unprinted),
                &step,
            )],
        };
        async move {
            let Some(result) = self.trials.dispatch(request).await else {
                self.lost.store(true, Ordering::Relaxed);
                return Err("cancelled".to_string());
            };
            wire::step_value(&result, self.particles, keep_state)
                .map_err(|e| format!("a worker sent an unusable result: {e}"))?
        }
    }
}

impl TrialRunner for RemoteTrials {
    fn run(&self, trial: Trial) -> impl Future<Output = TrialOutcome> + Send {
        let key = wire::trial_key(&trial);
        async move {
            match self.store.trial(&self.job, &key) {
                Ok(Some(saved)) => match wire::trial_outcome(&saved, self.driven_points) {
                    Ok(outcome) => {
                        self.replayed.fetch_add(1, Ordering::Relaxed);
                        return outcome;
                    }
                    Err(e) => warn!(job = %self.job, "ignoring an unreadable checkpoint: {e}"),
                },
                Ok(None) => {}
                Err(e) => warn!(job = %self.job, "cannot read the checkpoint: {e}"),
            }
            let result = match &self.frame_steps {
                Some(steps) => self.run_in_steps(&trial, steps).await,
                None => self.run_whole(&trial).await,
            };
            // A cancelled fit's partial outcome is not checkpointed: it would answer the
            // trial after a restart.
            let Some(result) = result.filter(|_| !self.cancel.load(Ordering::Relaxed)) else {
                return TrialOutcome::failed("cancelled");
            };
            match wire::trial_outcome(&result, self.driven_points) {
                Ok(outcome) => {
                    if let Err(e) = self.store.put_trial(&self.job, &key, &result) {
                        warn!(job = %self.job, "cannot checkpoint a trial: {e}");
                    }
                    outcome
                }
                Err(e) => TrialOutcome::failed(format!("a worker sent an unusable result: {e}")),
            }
        }
    }
}
