//! The record of one failed evaluation.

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
