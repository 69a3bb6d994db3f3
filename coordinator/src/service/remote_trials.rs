//! Trials run by the worker pool, checkpointed in the store: a trial a job has already
//! completed (before a restart, say) is answered from the store without running again.

use std::future::Future;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use clothfit_proto as pb;
use tokio::sync::Semaphore;
use tracing::warn;

use crate::fit::{Trial, TrialOutcome, TrialRunner};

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
    pub driven_points: usize,
    pub cancel: Arc<AtomicBool>,
    /// The job's queue slots (`--max-queued`): a trial waits here while the job has that many
    /// candidates queued.
    pub room: Arc<Semaphore>,
    pub next_id: AtomicU64,
    /// Trials answered from the checkpoint.
    pub replayed: AtomicU64,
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
            let id = self.next_id.fetch_add(1, Ordering::Relaxed);
            let request = pb::EvaluateRequest {
                scene_id: self.scene_id.clone(),
                inner: Some(self.inner),
                candidates: vec![wire::candidate(id, &trial)],
            };
            let cancelled = || async {
                while !self.cancel.load(Ordering::Relaxed) {
                    tokio::time::sleep(CANCEL_POLL).await;
                }
            };
            let submission = tokio::select! {
                s = self.pool.submit_within(&self.job, request, &self.room) => s,
                () = cancelled() => return TrialOutcome::failed("cancelled"),
            };
            let result = tokio::select! {
                r = submission.result() => r,
                () = cancelled() => None,
            };
            let Some(result) = result else {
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
