//! The optimiser's error type.

use thiserror::Error;

/// Why a search could not be set up, or why it found no usable point.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum AppsError {
    /// A problem needs at least one variable to search over.
    #[error("the problem has no variables")]
    NoVariables,
    /// Bounds must be finite with `lower < upper`, or the scaled space is undefined.
    #[error("variable {index}: bounds [{lower}, {upper}] must be finite with lower < upper")]
    InvalidBounds {
        /// Position of the variable in the problem.
        index: usize,
        /// The given lower bound.
        lower: f64,
        /// The given upper bound.
        upper: f64,
    },
    /// A log-scaled variable searches `log10(x)`, which needs `x > 0` everywhere.
    #[error("variable {index}: a log-scaled variable needs lower > 0, got {lower}")]
    LogBoundNotPositive {
        /// Position of the variable in the problem.
        index: usize,
        /// The given lower bound.
        lower: f64,
    },
    /// The start point must be feasible: the search never leaves the bounds.
    #[error("variable {index}: start {value} lies outside [{lower}, {upper}]")]
    StartOutOfBounds {
        /// Position of the variable in the problem.
        index: usize,
        /// The given start value.
        value: f64,
        /// The variable's lower bound.
        lower: f64,
        /// The variable's upper bound.
        upper: f64,
    },
    /// A per-variable initial step must be a positive, finite fraction of the scaled range.
    #[error("variable {index}: initial step {step} must be finite and > 0")]
    InvalidInitialStep {
        /// Position of the variable in the problem.
        index: usize,
        /// The given step.
        step: f64,
    },
    /// An [`AppsConfig`](super::AppsConfig) field is out of its range.
    #[error("config `{name}` = {value} is invalid: expected {expected}")]
    InvalidConfig {
        /// The field's name.
        name: &'static str,
        /// The given value (integers converted to `f64`).
        value: f64,
        /// The accepted range, in words.
        expected: &'static str,
    },
    /// A worker pool without threads would never evaluate anything.
    #[error("a worker pool needs at least one thread")]
    NoThreads,
    /// The operating system refused a worker thread.
    #[error("could not start worker thread {index}")]
    ThreadSpawn {
        /// Index of the thread that failed to start.
        index: usize,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// Every evaluation failed, so there is no best point to report.
    #[error(
        "no evaluation returned a finite value ({evaluations} evaluations, {failures} failed)"
    )]
    NoFiniteValue {
        /// Evaluator calls made.
        evaluations: u64,
        /// Evaluations that failed (all of them).
        failures: u64,
        /// The reason given by the last failure, if any.
        last_reason: Option<String>,
    },
}
