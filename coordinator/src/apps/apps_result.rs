//! What a finished search reports.

use std::time::Duration;

use super::{FailedEvaluation, HistoryEntry, StopReason};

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
