//! The validated set of variables a search runs over.

use super::{AppsError, Variable};

/// A validated list of [`Variable`]s: finite ordered bounds, positive log bounds, feasible
/// start values and positive steps, so the search itself never meets a bad variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    variables: Vec<Variable>,
}

impl Problem {
    /// Checks every variable and keeps them in order; the objective receives `x[i]` for
    /// `variables[i]`.
    pub fn new(variables: Vec<Variable>) -> Result<Self, AppsError> {
        if variables.is_empty() {
            return Err(AppsError::NoVariables);
        }
        for (index, v) in variables.iter().enumerate() {
            check_variable(index, v)?;
        }
        Ok(Self { variables })
    }

    /// The variables, in the order the objective receives them.
    pub fn variables(&self) -> &[Variable] {
        &self.variables
    }

    /// The number of variables.
    pub fn dimension(&self) -> usize {
        self.variables.len()
    }
}

fn check_variable(index: usize, v: &Variable) -> Result<(), AppsError> {
    let (lower, upper) = (v.lower, v.upper);
    if !lower.is_finite() || !upper.is_finite() || lower >= upper {
        return Err(AppsError::InvalidBounds {
            index,
            lower,
            upper,
        });
    }
    if v.log && lower <= 0.0 {
        return Err(AppsError::LogBoundNotPositive { index, lower });
    }
    if let Some(value) = v.start {
        if !(lower..=upper).contains(&value) {
            return Err(AppsError::StartOutOfBounds {
                index,
                value,
                lower,
                upper,
            });
        }
    }
    if let Some(step) = v.initial_step {
        if !step.is_finite() || step <= 0.0 {
            return Err(AppsError::InvalidInitialStep { index, step });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_variables_with_their_index() {
        let ok = Variable::linear(0.0, 1.0);
        let cases = [
            Variable::linear(1.0, 1.0),
            Variable::linear(f64::NAN, 1.0),
            Variable::linear(0.0, f64::INFINITY),
            Variable::log10(0.0, 1.0),
            ok.with_start(2.0),
            ok.with_initial_step(0.0),
        ];
        for bad in cases {
            let err = Problem::new(vec![ok, bad]).expect_err("bad variable accepted");
            let index = match err {
                AppsError::InvalidBounds { index, .. }
                | AppsError::LogBoundNotPositive { index, .. }
                | AppsError::StartOutOfBounds { index, .. }
                | AppsError::InvalidInitialStep { index, .. } => index,
                other => panic!("unexpected error {other:?} for {bad:?}"),
            };
            assert_eq!(index, 1, "{bad:?}");
        }
        assert!(matches!(Problem::new(vec![]), Err(AppsError::NoVariables)));
        assert_eq!(
            Problem::new(vec![ok; 3]).map(|p| p.dimension()).ok(),
            Some(3)
        );
    }
}
