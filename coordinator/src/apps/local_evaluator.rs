//! An evaluator that runs a blocking closure on a local thread pool.

use std::future::Future;
use std::sync::Arc;

use super::{AppsError, EvalOutcome, Evaluator, WorkerPool};

type Objective = dyn Fn(&[f64]) -> EvalOutcome + Send + Sync;

/// Runs a blocking objective on a [`WorkerPool`], one evaluation per thread at a time.
///
/// The in-process counterpart of a remote worker pool. Several evaluators may share one pool
/// ([`LocalEvaluator::with_pool`]), for instance an outer objective that runs an inner search
/// on the same threads; see [`WorkerPool`] for why that does not deadlock. A panicking
/// objective yields [`EvalOutcome::Failed`].
#[derive(Clone)]
pub struct LocalEvaluator {
    pool: WorkerPool,
    objective: Arc<Objective>,
}

impl std::fmt::Debug for LocalEvaluator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalEvaluator")
            .field("pool", &self.pool)
            .finish_non_exhaustive()
    }
}

impl LocalEvaluator {
    /// Runs `objective` on a new pool of `threads` threads.
    pub fn new<F>(threads: usize, objective: F) -> Result<Self, AppsError>
    where
        F: Fn(&[f64]) -> EvalOutcome + Send + Sync + 'static,
    {
        Ok(Self::with_pool(WorkerPool::new(threads)?, objective))
    }

    /// Runs `objective` on an existing pool.
    pub fn with_pool<F>(pool: WorkerPool, objective: F) -> Self
    where
        F: Fn(&[f64]) -> EvalOutcome + Send + Sync + 'static,
    {
        Self {
            pool,
            objective: Arc::new(objective),
        }
    }

    /// The pool the evaluations run on.
    pub fn pool(&self) -> &WorkerPool {
        &self.pool
    }
}

impl Evaluator for LocalEvaluator {
    fn evaluate(&self, x: &[f64]) -> impl Future<Output = EvalOutcome> + Send {
        let objective = Arc::clone(&self.objective);
        let x = x.to_vec();
        self.pool.submit(Box::new(move || objective(&x)))
    }
}
