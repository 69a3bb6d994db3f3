//! An evaluator that runs the objective on the caller's thread.

use std::future::Future;

use super::{EvalOutcome, Evaluator};

/// Runs a closure synchronously when the optimiser asks for a point: no threads, no
/// concurrency. For cheap objectives, where a thread hand-off would cost more than the
/// evaluation, and for tests.
#[derive(Debug, Clone)]
pub struct InlineEvaluator<F> {
    objective: F,
}

impl<F> InlineEvaluator<F>
where
    F: Fn(&[f64]) -> EvalOutcome + Send + Sync,
{
    /// Wraps `objective`.
    pub fn new(objective: F) -> Self {
        Self { objective }
    }
}

impl<F> Evaluator for InlineEvaluator<F>
where
    F: Fn(&[f64]) -> EvalOutcome + Send + Sync,
{
    fn evaluate(&self, x: &[f64]) -> impl Future<Output = EvalOutcome> + Send {
        std::future::ready((self.objective)(x))
    }
}
