//! The pattern-search state: best point, compass directions and their steps.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::AppsConfig;

/// Identifies a trial; increasing in generation order, which is the canonical processing
/// order of deterministic mode.
pub(crate) type TrialId = u64;

/// A candidate point generated from the best point along one direction.
#[derive(Debug, Clone)]
pub(crate) struct Trial {
    pub(crate) id: TrialId,
    /// Scaled coordinates.
    pub(crate) point: Vec<f64>,
    /// Index into the directions: `2i` is `+eᵢ`, `2i + 1` is `−eᵢ`.
    pub(crate) direction: usize,
    /// The step that generated it, for the sufficient-decrease test and the step reset.
    pub(crate) step: f64,
    /// Generation of the best point it was generated from; stale once the best moves on.
    pub(crate) parent: u64,
}

/// What processing a trial's result did to the search.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Verdict {
    /// The trial is the new best point.
    NewBest,
    /// The trial failed and its direction's step contracted.
    Contracted,
    /// The trial came from an older best point and was discarded.
    Stale,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DirectionState {
    /// Needs a trial.
    Ready,
    /// Its trial from the current best is in flight.
    Pending(TrialId),
    /// Its step is below the tolerance: no more trials until a new best point.
    Converged,
}

#[derive(Debug, Clone, Copy)]
struct Direction {
    step: f64,
    state: DirectionState,
}

/// The generating set search state (HOPSPACK's `GssIterator`): compass directions `±eᵢ` in
/// the scaled space, each with its own step and at most one trial in flight.
#[derive(Debug, Clone)]
pub(crate) struct GssIterator {
    best_point: Vec<f64>,
    /// `+∞` while the best point is a failed start point, so any finite value beats it.
    best_value: f64,
    generation: u64,
    directions: Vec<Direction>,
    rng: ChaCha8Rng,
    next_id: TrialId,
    step_tolerance: f64,
    contraction: f64,
    sufficient_decrease: f64,
    reset_floor: f64,
    same_point_tolerance: f64,
}

impl GssIterator {
    /// Starts from an evaluated point; `steps[i]` is variable `i`'s initial (scaled) step.
    pub(crate) fn new(
        start: Vec<f64>,
        value: Option<f64>,
        steps: &[f64],
        config: &AppsConfig,
    ) -> Self {
        let directions = steps
            .iter()
            .flat_map(|&step| [step, step])
            .map(|step| Direction {
                step,
                state: if step < config.step_tolerance {
                    DirectionState::Converged
                } else {
                    DirectionState::Ready
                },
            })
            .collect();
        Self {
            best_point: start,
            best_value: value.unwrap_or(f64::INFINITY),
            generation: 0,
            directions,
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            next_id: 0,
            step_tolerance: config.step_tolerance,
            contraction: config.contraction,
            sufficient_decrease: config.sufficient_decrease,
            reset_floor: config.reset_floor(),
            same_point_tolerance: config.cache_tolerance,
        }
    }

    pub(crate) fn best_point(&self) -> &[f64] {
        &self.best_point
    }

    /// The best finite value, if any evaluation succeeded.
    pub(crate) fn best_value(&self) -> Option<f64> {
        self.best_value.is_finite().then_some(self.best_value)
    }

    /// Sets the start point's value once its evaluation succeeded.
    pub(crate) fn set_start_value(&mut self, value: f64) {
        self.best_value = value;
    }

    /// Every step is below the tolerance.
    pub(crate) fn is_converged(&self) -> bool {
        self.directions
            .iter()
            .all(|d| d.state == DirectionState::Converged)
    }

    /// The largest step, for progress reports.
    pub(crate) fn max_step(&self) -> f64 {
        self.directions.iter().map(|d| d.step).fold(0.0, f64::max)
    }

    /// A trial along a randomly chosen direction that needs one, or `None` if none does.
    /// A direction whose step is fully blocked by a bound fails without an evaluation.
    pub(crate) fn next_trial(&mut self) -> Option<Trial> {
        loop {
            let ready: Vec<usize> = (0..self.directions.len())
                .filter(|&d| self.directions[d].state == DirectionState::Ready)
                .collect();
            if ready.is_empty() {
                return None;
            }
            let direction = ready[self.rng.gen_range(0..ready.len())];
            let step = self.directions[direction].step;
            let variable = direction / 2;
            let sign = if direction.is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            let mut point = self.best_point.clone();
            point[variable] = (point[variable] + sign * step).clamp(0.0, 1.0);
            if (point[variable] - self.best_point[variable]).abs() <= self.same_point_tolerance {
                self.contract(direction);
                continue;
            }
            let id = self.next_id;
            self.next_id += 1;
            self.directions[direction].state = DirectionState::Pending(id);
            return Some(Trial {
                id,
                point,
                direction,
                step,
                parent: self.generation,
            });
        }
    }

    /// Hands back a trial that was never evaluated (the budget ran out), so its direction can
    /// generate again.
    pub(crate) fn release(&mut self, trial: &Trial) {
        let direction = &mut self.directions[trial.direction];
        if direction.state == DirectionState::Pending(trial.id) {
            direction.state = DirectionState::Ready;
        }
    }

    /// Folds in a trial's result (`None` for a failed evaluation).
    ///
    /// Any trial, stale or not, that passes `f < f_best − α·Δ²` becomes the best point. Then,
    /// as in HOPSPACK, every direction restarts from the new point with the step that found it
    /// (at least the reset floor), so its own direction keeps its step and the others take the
    /// same one. A failed trial from the current best contracts its direction; a failed stale
    /// trial says nothing about the current best and is discarded.
    pub(crate) fn process(&mut self, trial: &Trial, value: Option<f64>) -> Verdict {
        let threshold = self.best_value - self.sufficient_decrease * trial.step * trial.step;
        if let Some(value) = value.filter(|&v| v < threshold) {
            self.best_point.clone_from(&trial.point);
            self.best_value = value;
            self.generation += 1;
            let step = trial.step.max(self.reset_floor);
            for direction in &mut self.directions {
                *direction = Direction {
                    step,
                    state: DirectionState::Ready,
                };
            }
            return Verdict::NewBest;
        }
        let current = trial.parent == self.generation
            && self.directions[trial.direction].state == DirectionState::Pending(trial.id);
        if current {
            self.contract(trial.direction);
            Verdict::Contracted
        } else {
            Verdict::Stale
        }
    }

    fn contract(&mut self, direction: usize) {
        let d = &mut self.directions[direction];
        d.step *= self.contraction;
        d.state = if d.step < self.step_tolerance {
            DirectionState::Converged
        } else {
            DirectionState::Ready
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn iterator(start: Vec<f64>, value: f64) -> GssIterator {
        let steps = vec![0.25; start.len()];
        GssIterator::new(start, Some(value), &steps, &AppsConfig::default())
    }

    #[test]
    fn one_trial_per_direction_then_none() {
        let mut gss = iterator(vec![0.5, 0.5], 1.0);
        let trials: Vec<Trial> = std::iter::from_fn(|| gss.next_trial()).collect();
        let mut directions: Vec<usize> = trials.iter().map(|t| t.direction).collect();
        directions.sort_unstable();
        assert_eq!(directions, vec![0, 1, 2, 3]);
        for t in &trials {
            let moved = t.point[t.direction / 2] - 0.5;
            let sign = if t.direction % 2 == 0 { 1.0 } else { -1.0 };
            assert_eq!(moved, sign * 0.25, "{t:?}");
        }
    }

    #[test]
    fn blocked_direction_converges_without_a_trial() {
        // On the upper bound of x0, +e0 is fully blocked.
        let mut gss = iterator(vec![1.0, 0.5], 1.0);
        let trials: Vec<Trial> = std::iter::from_fn(|| gss.next_trial()).collect();
        assert!(trials.iter().all(|t| t.direction != 0), "{trials:?}");
        assert_eq!(trials.len(), 3);
    }

    #[test]
    fn sufficient_decrease_contraction_reset_and_staleness() {
        let mut gss = iterator(vec![0.5, 0.5], 1.0);
        let trials: Vec<Trial> = std::iter::from_fn(|| gss.next_trial()).collect();
        let alpha_step2 = 0.01 * 0.25 * 0.25;
        // Not a sufficient decrease: contracts.
        assert_eq!(
            gss.process(&trials[0], Some(1.0 - alpha_step2 / 2.0)),
            Verdict::Contracted
        );
        assert_eq!(gss.directions[trials[0].direction].step, 0.125);
        // A sufficient decrease: new best, all steps reset to the trial's step.
        assert_eq!(gss.process(&trials[1], Some(0.5)), Verdict::NewBest);
        assert!(gss
            .directions
            .iter()
            .all(|d| d.step == 0.25 && d.state == DirectionState::Ready));
        // Old-parent failures are discarded; an old-parent success still counts.
        assert_eq!(gss.process(&trials[2], None), Verdict::Stale);
        assert_eq!(gss.process(&trials[3], Some(0.1)), Verdict::NewBest);
        assert_eq!(gss.best_point(), trials[3].point.as_slice());
    }

    #[test]
    fn anything_finite_beats_a_failed_start() {
        let steps = [0.25];
        let mut gss = GssIterator::new(vec![0.5], None, &steps, &AppsConfig::default());
        assert_eq!(gss.best_value(), None);
        let trial = gss.next_trial().expect("a trial");
        assert_eq!(gss.process(&trial, Some(1e300)), Verdict::NewBest);
        assert_eq!(gss.best_value(), Some(1e300));
    }
}
