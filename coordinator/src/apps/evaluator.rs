//! The seam between the optimiser and whatever computes the objective.

use std::future::Future;
use std::sync::Arc;

use super::EvalOutcome;

/// Computes the objective at one point, asynchronously.
///
/// The optimiser keeps several of these futures in flight and uses each result as it arrives,
/// so an implementation only has to start the work and resolve when it is done: a thread pool
/// ([`LocalEvaluator`](super::LocalEvaluator)), a remote worker pool, or the calling thread
/// ([`InlineEvaluator`](super::InlineEvaluator)). One point per call rather than a batch keeps
/// the search asynchronous; a remote implementation may still batch the calls it receives.
///
/// `x` is in the user's units, in the order of the problem's variables, always within bounds.
pub trait Evaluator: Send + Sync {
    /// Evaluates the objective at `x`. Dropping the future abandons the evaluation.
    fn evaluate(&self, x: &[f64]) -> impl Future<Output = EvalOutcome> + Send;
}

impl<E: Evaluator> Evaluator for &E {
    fn evaluate(&self, x: &[f64]) -> impl Future<Output = EvalOutcome> + Send {
        (**self).evaluate(x)
    }
}

impl<E: Evaluator> Evaluator for Arc<E> {
    fn evaluate(&self, x: &[f64]) -> impl Future<Output = EvalOutcome> + Send {
        (**self).evaluate(x)
    }
}
