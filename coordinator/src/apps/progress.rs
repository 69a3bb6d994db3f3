//! Progress reports for a caller's progress bar.

use std::time::Duration;

/// A snapshot of the search, sent after every finished evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// Evaluations finished so far.
    pub evaluations: u64,
    /// Trials answered from the cache (or merged with one in flight) so far.
    pub cache_hits: u64,
    /// Best finite value so far, if any.
    pub best_value: Option<f64>,
    /// Where it was found (unscaled variables), when there is one.
    pub best_x: Option<Vec<f64>>,
    /// The largest step; the search ends when it falls below the step tolerance.
    pub max_step: f64,
    /// Time since the search started.
    pub elapsed: Duration,
}
