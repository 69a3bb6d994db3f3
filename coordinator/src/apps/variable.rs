//! One bounded search variable.

/// A search variable: its bounds, its scaling, and optionally where and how boldly to start.
///
/// The search maps `[lower, upper]` onto the scaled interval `[0, 1]`, linearly or (with
/// `log`) in `log10`, so steps and tolerances are fractions of the range (of decades, for log
/// variables) and the same numbers suit every variable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variable {
    /// Lower bound, in the variable's own units; finite, and `> 0` when `log` is set.
    pub lower: f64,
    /// Upper bound, in the variable's own units; finite and `> lower`.
    pub upper: f64,
    /// Search `log10(x)` instead of `x`: for parameters spanning decades (stiffnesses, damping).
    pub log: bool,
    /// Start value in the variable's units; `None` starts at the middle of the scaled range
    /// (the geometric mean of the bounds for log variables).
    pub start: Option<f64>,
    /// Initial step as a fraction of the scaled range; `None` uses
    /// [`AppsConfig::initial_step`](super::AppsConfig::initial_step). A warm start uses a small
    /// step here so the search stays near a good start instead of probing far away first.
    pub initial_step: Option<f64>,
}

impl Variable {
    /// A variable searched linearly over `[lower, upper]`.
    pub fn linear(lower: f64, upper: f64) -> Self {
        Self {
            lower,
            upper,
            log: false,
            start: None,
            initial_step: None,
        }
    }

    /// A variable searched in `log10` over `[lower, upper]` (`lower > 0`).
    pub fn log10(lower: f64, upper: f64) -> Self {
        Self {
            log: true,
            ..Self::linear(lower, upper)
        }
    }

    /// Starts the search at `value` (in the variable's units).
    #[must_use]
    pub fn with_start(self, value: f64) -> Self {
        Self {
            start: Some(value),
            ..self
        }
    }

    /// Starts with a step of `step` times the scaled range.
    #[must_use]
    pub fn with_initial_step(self, step: f64) -> Self {
        Self {
            initial_step: Some(step),
            ..self
        }
    }
}
