//! Why a search ended.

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
