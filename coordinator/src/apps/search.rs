//! One run of the search: the loop that feeds trials to the conveyor and folds results back.

use std::time::Instant;

use super::conveyor::{Completion, Conveyor, Offer};
use super::gss_iterator::{GssIterator, Trial, Verdict};
use super::scaling::Scaling;
use super::{
    AppsConfig, AppsError, AppsResult, EvalOutcome, Evaluator, FailedEvaluation, HistoryEntry,
    Progress, StopReason,
};

/// The progress callback, borrowed from [`Apps`](super::Apps) for one run.
pub(crate) type ProgressSink<'a> = Option<&'a mut (dyn FnMut(&Progress) + Send + 'static)>;

/// Where a search starts, in scaled coordinates.
pub(crate) struct Start {
    pub(crate) point: Vec<f64>,
    /// Initial step per variable.
    pub(crate) steps: Vec<f64>,
}

/// The state of one run (HOPSPACK's mediator between the iterator and the conveyor).
pub(crate) struct Search<'a, E> {
    config: &'a AppsConfig,
    scaling: &'a Scaling,
    conveyor: Conveyor<'a, E>,
    gss: GssIterator,
    progress: ProgressSink<'a>,
    started: Instant,
    max_concurrent: usize,
    /// Evaluations finished.
    finished: u64,
    history: Vec<HistoryEntry>,
    failures: Vec<FailedEvaluation>,
}

impl<'a, E: Evaluator> Search<'a, E> {
    pub(crate) fn new(
        config: &'a AppsConfig,
        scaling: &'a Scaling,
        evaluator: &'a E,
        start: &Start,
        progress: ProgressSink<'a>,
    ) -> Self {
        Self {
            config,
            scaling,
            conveyor: Conveyor::new(evaluator, scaling, config.cache_tolerance, config.cache),
            gss: GssIterator::new(start.point.clone(), None, &start.steps, config),
            progress,
            started: Instant::now(),
            max_concurrent: config.max_concurrent.unwrap_or(2 * start.steps.len()),
            finished: 0,
            history: Vec::new(),
            failures: Vec::new(),
        }
    }

    /// Evaluates the start point, searches until a stop condition, and reports.
    pub(crate) async fn run(mut self) -> Result<AppsResult, AppsError> {
        self.conveyor
            .submit(self.gss.best_point().to_vec(), Vec::new());
        if let Some(completion) = self.conveyor.next_completion().await {
            self.complete(completion);
        }
        let stop = if self.config.deterministic {
            self.run_waves().await
        } else {
            self.run_asynchronous().await
        };
        self.finish(stop)
    }

    /// Keeps the conveyor full and uses each result as soon as it arrives.
    async fn run_asynchronous(&mut self) -> StopReason {
        loop {
            if self.target_reached() {
                return StopReason::ObjectiveTarget;
            }
            while self.conveyor.in_flight() < self.max_concurrent {
                let Some(trial) = self.gss.next_trial() else {
                    break;
                };
                match self.conveyor.offer(trial) {
                    Offer::Known(trial, outcome) => {
                        self.apply(&trial, &outcome);
                        if self.target_reached() {
                            return StopReason::ObjectiveTarget;
                        }
                    }
                    Offer::Merged => {}
                    Offer::New(trial) => {
                        if !self.submit_within_budget(trial) {
                            break;
                        }
                    }
                }
            }
            if self.gss.is_converged() {
                return StopReason::StepTolerance;
            }
            match self.conveyor.next_completion().await {
                Some(completion) => self.complete(completion),
                // Not converged and nothing in flight: only the budget stops new trials.
                None => return self.idle_reason(),
            }
        }
    }

    /// Deterministic mode: generates a wave of trials from the current state, waits for all of
    /// them, and folds the results in trial order, so timing and thread count cannot matter.
    async fn run_waves(&mut self) -> StopReason {
        loop {
            if self.target_reached() {
                return StopReason::ObjectiveTarget;
            }
            if self.gss.is_converged() {
                return StopReason::StepTolerance;
            }
            let mut results: Vec<(Trial, EvalOutcome)> = Vec::new();
            while self.conveyor.in_flight() < self.max_concurrent {
                let Some(trial) = self.gss.next_trial() else {
                    break;
                };
                match self.conveyor.offer(trial) {
                    Offer::Known(trial, outcome) => results.push((trial, outcome)),
                    Offer::Merged => {}
                    Offer::New(trial) => {
                        if !self.submit_within_budget(trial) {
                            break;
                        }
                    }
                }
            }
            if results.is_empty() && self.conveyor.in_flight() == 0 {
                return self.idle_reason();
            }
            while let Some(completion) = self.conveyor.next_completion().await {
                self.record(&completion);
                let outcome = completion.outcome;
                results.extend(completion.waiters.into_iter().map(|t| (t, outcome.clone())));
            }
            results.sort_by_key(|(trial, _)| trial.id);
            for (trial, outcome) in &results {
                self.apply(trial, outcome);
            }
            self.report();
        }
    }

    /// Submits a trial that needs an evaluation, or hands it back if the budget is spent.
    fn submit_within_budget(&mut self, trial: Trial) -> bool {
        let within = self
            .config
            .max_evaluations
            .is_none_or(|max| self.conveyor.evaluations < max);
        if within {
            self.conveyor.submit(trial.point.clone(), vec![trial]);
        } else {
            self.gss.release(&trial);
        }
        within
    }

    /// Why the search stops when there is nothing left to wait for.
    fn idle_reason(&self) -> StopReason {
        if self.gss.is_converged() {
            StopReason::StepTolerance
        } else {
            StopReason::MaxEvaluations
        }
    }

    fn target_reached(&self) -> bool {
        match (self.config.objective_target, self.gss.best_value()) {
            (Some(target), Some(best)) => best <= target,
            _ => false,
        }
    }

    /// Records a finished evaluation and folds in its waiters (the start point has none).
    fn complete(&mut self, completion: Completion) {
        self.record(&completion);
        if completion.waiters.is_empty() {
            if let Some(value) = completion.outcome.finite_value() {
                self.gss.set_start_value(value);
                self.push_history(value);
            }
        }
        // Waiters are stored in generation order, which is also the canonical order.
        for trial in &completion.waiters {
            self.apply(trial, &completion.outcome);
        }
        self.report();
    }

    fn record(&mut self, completion: &Completion) {
        self.finished += 1;
        if let EvalOutcome::Failed { reason } = &completion.outcome {
            self.failures.push(FailedEvaluation {
                evaluation: self.finished,
                x: completion.x.clone(),
                reason: reason.clone(),
            });
        }
    }

    fn apply(&mut self, trial: &Trial, outcome: &EvalOutcome) {
        let value = outcome.finite_value();
        if self.gss.process(trial, value) == Verdict::NewBest {
            if let Some(value) = value {
                self.push_history(value);
            }
        }
    }

    fn push_history(&mut self, best_value: f64) {
        self.history.push(HistoryEntry {
            evaluation: self.finished,
            elapsed: self.started.elapsed(),
            best_value,
        });
    }

    fn report(&mut self) {
        let progress = Progress {
            evaluations: self.finished,
            cache_hits: self.conveyor.cache_hits + self.conveyor.merged,
            best_value: self.gss.best_value(),
            best_x: self
                .gss
                .best_value()
                .map(|_| self.scaling.to_unscaled(self.gss.best_point())),
            max_step: self.gss.max_step(),
            elapsed: self.started.elapsed(),
        };
        if let Some(callback) = self.progress.as_mut() {
            callback(&progress);
        }
    }

    fn finish(mut self, stop: StopReason) -> Result<AppsResult, AppsError> {
        let Some(best_value) = self.gss.best_value() else {
            return Err(AppsError::NoFiniteValue {
                evaluations: self.conveyor.evaluations,
                failures: self.failures.len() as u64,
                last_reason: self.failures.last().map(|f| f.reason.clone()),
            });
        };
        self.push_history(best_value);
        Ok(AppsResult {
            best_x: self.scaling.to_unscaled(self.gss.best_point()),
            best_value,
            evaluations: self.conveyor.evaluations,
            cache_hits: self.conveyor.cache_hits,
            merged: self.conveyor.merged,
            abandoned: self.conveyor.in_flight() as u64,
            stop,
            history: self.history,
            failures: self.failures,
            elapsed: self.started.elapsed(),
        })
    }
}
