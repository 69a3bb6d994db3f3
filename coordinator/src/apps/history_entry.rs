//! The best-value-so-far curve, for progress plots.

use std::time::Duration;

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
