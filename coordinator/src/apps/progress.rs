//! Progress reports for a caller's progress bar.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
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

/// The best value as the search last reported it, shared with its objective. Read when the
/// search asks for an evaluation, a bound from it is the same for every evaluation of a
/// deterministic wave, however soon a worker is free.
#[derive(Debug, Clone)]
pub struct Incumbent(Arc<AtomicU64>);

impl Incumbent {
    /// No value reported yet: the bound is infinite.
    pub fn new() -> Incumbent {
        Incumbent(Arc::new(AtomicU64::new(f64::INFINITY.to_bits())))
    }

    /// Takes the best value from a progress report.
    pub fn record(&self, progress: &Progress) {
        if let Some(best) = progress.best_value {
            self.0.store(best.to_bits(), Ordering::Relaxed);
        }
    }

    /// The last best value reported, infinite before the first.
    pub fn value(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
}

impl Default for Incumbent {
    fn default() -> Self {
        Incumbent::new()
    }
}
