//! What a finished search reports.

use std::time::Duration;

/// Why the search stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum StopReason {
    /// Every step fell below the step tolerance: a (local) minimum to that resolution.
    StepTolerance,
    /// The evaluation budget ran out.
    MaxEvaluations,
    /// The best value reached the objective target.
    ObjectiveTarget,
}

/// One point of the best-value-so-far curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistoryEntry {
    /// Evaluations finished when this value became the best (1 is the start point).
    pub evaluation: u64,
    /// Time since the search started.
    pub elapsed: Duration,
    /// The best value from then on.
    pub best_value: f64,
}

/// A failed evaluation, kept so a caller can see where and why the objective failed.
#[derive(Debug, Clone, PartialEq)]
pub struct FailedEvaluation {
    /// Index of the finished evaluation (1 is the start point).
    pub evaluation: u64,
    /// The point, in user units.
    pub x: Vec<f64>,
    /// The reason the evaluator gave.
    pub reason: String,
}

/// The outcome of a search.
#[derive(Debug, Clone, PartialEq)]
pub struct AppsResult {
    /// The best point, in user units.
    pub best_x: Vec<f64>,
    /// Its value.
    pub best_value: f64,
    /// Evaluator calls made (cache hits and merged duplicates excluded).
    pub evaluations: u64,
    /// Trials answered from the cache without a call.
    pub cache_hits: u64,
    /// Trials that shared an identical evaluation already in flight.
    pub merged: u64,
    /// Evaluations still in flight at the stop, whose results were not used (asynchronous mode).
    pub abandoned: u64,
    /// Why the search stopped.
    pub stop: StopReason,
    /// The best value after each improvement, ending with an entry at the stop.
    pub history: Vec<HistoryEntry>,
    /// Every failed evaluation, in the order they finished.
    pub failures: Vec<FailedEvaluation>,
    /// Total wall time.
    pub elapsed: Duration,
}
