//! Tuning knobs of the search.

use super::AppsError;

/// How the search runs. Plain data; [`Default`] gives HOPSPACK's defaults translated to the
/// `[0, 1]` scaled space. Steps and tolerances are fractions of each variable's (log) range.
#[derive(Debug, Clone, PartialEq)]
pub struct AppsConfig {
    /// First step of every direction, as a fraction of the range. Default 0.25: HOPSPACK's
    /// 1.0 "scaled unit" is the whole range, which sends the first trials to the bounds; a
    /// quarter still explores the box while keeping the first trials informative. Variables
    /// may override it ([`Variable::initial_step`](super::Variable::initial_step)).
    pub initial_step: f64,
    /// The search stops once every step is below this. Default 0.01 (1 % of the range).
    /// Lowering it buys accuracy at roughly `2n` evaluations per halving.
    pub step_tolerance: f64,
    /// Factor applied to a direction's step when its trial from the current best fails.
    /// Default 0.5; must lie in (0, 1). Closer to 1 searches more carefully but slower.
    pub contraction: f64,
    /// `α` of the sufficient-decrease test `f < f_best − α·Δ²`. Default 0.01. Raising it
    /// rejects marginal improvements (robust to noise); 0 accepts any decrease.
    pub sufficient_decrease: f64,
    /// Smallest step a new best point restarts its directions with; `None` uses
    /// `2 · step_tolerance` as HOPSPACK does, so a success never leaves a direction converged.
    pub minimum_step: Option<f64>,
    /// Points within this distance in every scaled coordinate are the same point: cached
    /// values are reused and duplicates in flight are evaluated once. Default 1e-9, far below
    /// any step, so only round-off separates two such points.
    pub cache_tolerance: f64,
    /// Answer a trial at a point evaluated before, or in flight, without a second call.
    /// Default true; false evaluates every trial (to measure what the cache saves).
    pub cache: bool,
    /// Most evaluator calls (cache hits excluded, the start point included); `None` for no
    /// limit. Evaluations still in flight when it is reached are awaited and used.
    pub max_evaluations: Option<u64>,
    /// Stop as soon as the best value is at or below this; `None` to disable.
    pub objective_target: Option<f64>,
    /// Seed of the random direction order.
    pub seed: u64,
    /// Process results in waves and in a canonical order, so the answer and the evaluation
    /// count do not depend on evaluator speed or thread count. Default false (asynchronous:
    /// each result is used as soon as it arrives, which keeps slow workers from idling others).
    pub deterministic: bool,
    /// Most evaluations in flight at once; `None` allows one per direction (`2n`).
    pub max_concurrent: Option<usize>,
}

impl Default for AppsConfig {
    fn default() -> Self {
        Self {
            initial_step: 0.25,
            step_tolerance: 0.01,
            contraction: 0.5,
            sufficient_decrease: 0.01,
            minimum_step: None,
            cache_tolerance: 1e-9,
            cache: true,
            max_evaluations: None,
            objective_target: None,
            seed: 0,
            deterministic: false,
            max_concurrent: None,
        }
    }
}

impl AppsConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), AppsError> {
        let positive = |name, value: f64| {
            check(
                name,
                value,
                value.is_finite() && value > 0.0,
                "a finite value > 0",
            )
        };
        positive("initial_step", self.initial_step)?;
        positive("step_tolerance", self.step_tolerance)?;
        if let Some(step) = self.minimum_step {
            positive("minimum_step", step)?;
        }
        check(
            "contraction",
            self.contraction,
            self.contraction > 0.0 && self.contraction < 1.0,
            "a value in (0, 1)",
        )?;
        let non_negative = |name, value: f64| {
            check(
                name,
                value,
                value.is_finite() && value >= 0.0,
                "a finite value >= 0",
            )
        };
        non_negative("sufficient_decrease", self.sufficient_decrease)?;
        non_negative("cache_tolerance", self.cache_tolerance)?;
        // A tolerance as large as a step would make trials "the same point" as their parent.
        check(
            "cache_tolerance",
            self.cache_tolerance,
            self.cache_tolerance < self.step_tolerance,
            "a value below step_tolerance",
        )?;
        if let Some(max) = self.max_evaluations {
            check(
                "max_evaluations",
                max as f64,
                max > 0,
                "at least 1 (the start point)",
            )?;
        }
        if let Some(target) = self.objective_target {
            check("objective_target", target, !target.is_nan(), "a number")?;
        }
        if let Some(max) = self.max_concurrent {
            check("max_concurrent", max as f64, max > 0, "at least 1")?;
        }
        Ok(())
    }

    /// The step a new best point restarts its directions with, at least.
    pub(crate) fn reset_floor(&self) -> f64 {
        self.minimum_step.unwrap_or(2.0 * self.step_tolerance)
    }
}

fn check(
    name: &'static str,
    value: f64,
    ok: bool,
    expected: &'static str,
) -> Result<(), AppsError> {
    if ok {
        Ok(())
    } else {
        Err(AppsError::InvalidConfig {
            name,
            value,
            expected,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_bad_fields_are_named() {
        assert!(AppsConfig::default().validate().is_ok());
        let cases: [(&str, AppsConfig); 6] = [
            (
                "contraction",
                AppsConfig {
                    contraction: 1.0,
                    ..AppsConfig::default()
                },
            ),
            (
                "step_tolerance",
                AppsConfig {
                    step_tolerance: 0.0,
                    ..AppsConfig::default()
                },
            ),
            (
                "initial_step",
                AppsConfig {
                    initial_step: f64::NAN,
                    ..AppsConfig::default()
                },
            ),
            (
                "cache_tolerance",
                AppsConfig {
                    cache_tolerance: -1.0,
                    ..AppsConfig::default()
                },
            ),
            (
                "max_evaluations",
                AppsConfig {
                    max_evaluations: Some(0),
                    ..AppsConfig::default()
                },
            ),
            (
                "max_concurrent",
                AppsConfig {
                    max_concurrent: Some(0),
                    ..AppsConfig::default()
                },
            ),
        ];
        for (field, config) in cases {
            match config.validate() {
                Err(AppsError::InvalidConfig { name, .. }) => assert_eq!(name, field),
                other => panic!("{field}: expected InvalidConfig, got {other:?}"),
            }
        }
    }
}
