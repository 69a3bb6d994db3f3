//! What one evaluation of the objective returns.

/// The result of evaluating the objective at one point.
///
/// Failures are ordinary values, not errors: a diverged simulation is a point the search must
/// avoid, not a reason to stop. A failure ranks worse than any finite value and never becomes
/// the best point.
#[derive(Debug, Clone, PartialEq)]
pub enum EvalOutcome {
    /// The objective's value; non-finite values are treated as failures.
    Value(f64),
    /// The objective could not be computed here.
    Failed {
        /// Why, for the failure log.
        reason: String,
    },
}

impl EvalOutcome {
    /// A failure with the given reason.
    pub fn failed(reason: impl Into<String>) -> Self {
        Self::Failed {
            reason: reason.into(),
        }
    }

    /// The value if it is a usable (finite) one.
    pub fn finite_value(&self) -> Option<f64> {
        match self {
            Self::Value(v) if v.is_finite() => Some(*v),
            _ => None,
        }
    }

    /// Turns NaN and infinities into failures, so the search only ever compares finite values.
    pub(crate) fn normalised(self) -> Self {
        match self {
            Self::Value(v) if !v.is_finite() => Self::Failed {
                reason: format!("the objective returned the non-finite value {v}"),
            },
            other => other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_values_become_failures() {
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let outcome = EvalOutcome::Value(v).normalised();
            assert!(
                matches!(outcome, EvalOutcome::Failed { .. }),
                "{v} gave {outcome:?}"
            );
            assert_eq!(outcome.finite_value(), None);
        }
        assert_eq!(
            EvalOutcome::Value(2.5).normalised(),
            EvalOutcome::Value(2.5)
        );
    }
}
