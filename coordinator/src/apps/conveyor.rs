//! Evaluations in flight, with the cache in front of them.

use futures::future::BoxFuture;
use futures::stream::{FuturesUnordered, StreamExt};

use super::cache::{same_point, Cache};
use super::gss_iterator::Trial;
use super::scaling::Scaling;
use super::{EvalOutcome, Evaluator};

/// What the conveyor did with an offered trial.
pub(crate) enum Offer {
    /// The point was evaluated before: here is its outcome, no call made.
    Known(Trial, EvalOutcome),
    /// The same point is already in flight; the trial will come back with its result.
    Merged,
    /// The point needs an evaluation; submit it (or release it when over budget).
    New(Trial),
}

/// A finished evaluation and the trials waiting on it.
pub(crate) struct Completion {
    /// User units, as the evaluator saw them.
    pub(crate) x: Vec<f64>,
    pub(crate) outcome: EvalOutcome,
    /// In generation order; empty for the start point.
    pub(crate) waiters: Vec<Trial>,
}

struct InFlight {
    id: u64,
    point: Vec<f64>,
    x: Vec<f64>,
    waiters: Vec<Trial>,
}

/// HOPSPACK's `Conveyor`: sends points to the evaluator, never the same point twice.
pub(crate) struct Conveyor<'a, E> {
    evaluator: &'a E,
    scaling: &'a Scaling,
    cache: Cache,
    tolerance: f64,
    /// False: every point is evaluated, the cache neither asked nor filled.
    caching: bool,
    in_flight: Vec<InFlight>,
    running: FuturesUnordered<BoxFuture<'a, (u64, EvalOutcome)>>,
    next_id: u64,
    /// Evaluator calls made.
    pub(crate) evaluations: u64,
    /// Trials answered from the cache.
    pub(crate) cache_hits: u64,
    /// Trials that shared an evaluation already in flight.
    pub(crate) merged: u64,
}

impl<'a, E: Evaluator> Conveyor<'a, E> {
    /// A conveyor whose cache (when `caching`) takes points within `tolerance` as one.
    pub(crate) fn new(
        evaluator: &'a E,
        scaling: &'a Scaling,
        tolerance: f64,
        caching: bool,
    ) -> Self {
        Self {
            evaluator,
            scaling,
            cache: Cache::new(tolerance),
            tolerance,
            caching,
            in_flight: Vec::new(),
            running: FuturesUnordered::new(),
            next_id: 0,
            evaluations: 0,
            cache_hits: 0,
            merged: 0,
        }
    }

    /// Evaluations in flight.
    pub(crate) fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// Answers a trial from the cache or attaches it to an identical evaluation in flight.
    pub(crate) fn offer(&mut self, trial: Trial) -> Offer {
        if !self.caching {
            return Offer::New(trial);
        }
        if let Some(outcome) = self.cache.get(&trial.point) {
            self.cache_hits += 1;
            return Offer::Known(trial, outcome.clone());
        }
        let tolerance = self.tolerance;
        if let Some(flight) = self
            .in_flight
            .iter_mut()
            .find(|f| same_point(&f.point, &trial.point, tolerance))
        {
            self.merged += 1;
            flight.waiters.push(trial);
            return Offer::Merged;
        }
        Offer::New(trial)
    }

    /// Starts evaluating `point` (scaled) for the given waiters.
    pub(crate) fn submit(&mut self, point: Vec<f64>, waiters: Vec<Trial>) {
        let id = self.next_id;
        self.next_id += 1;
        self.evaluations += 1;
        let x = self.scaling.to_unscaled(&point);
        let evaluator = self.evaluator;
        let arg = x.clone();
        self.running.push(Box::pin(async move {
            let outcome = evaluator.evaluate(&arg).await;
            (id, outcome)
        }));
        self.in_flight.push(InFlight {
            id,
            point,
            x,
            waiters,
        });
    }

    /// The next evaluation to finish, or `None` when nothing is in flight. Its outcome is
    /// normalised (non-finite values become failures) and cached.
    pub(crate) async fn next_completion(&mut self) -> Option<Completion> {
        let (id, outcome) = self.running.next().await?;
        let outcome = outcome.normalised();
        // Every running future has an in-flight entry with its id, pushed together in `submit`.
        let at = self.in_flight.iter().position(|f| f.id == id)?;
        let flight = self.in_flight.swap_remove(at);
        if self.caching {
            self.cache.insert(flight.point, outcome.clone());
        }
        Some(Completion {
            x: flight.x,
            outcome,
            waiters: flight.waiters,
        })
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};

    use futures::executor::block_on;

    use super::*;
    use crate::apps::{InlineEvaluator, Problem, Variable};

    fn trial(id: u64, point: Vec<f64>) -> Trial {
        Trial {
            id,
            point,
            direction: 0,
            step: 0.25,
            parent: 0,
        }
    }

    #[test]
    fn identical_points_in_flight_share_one_evaluation_then_hit_the_cache() {
        let problem = Problem::new(vec![Variable::linear(0.0, 10.0); 2]).expect("valid");
        let scaling = Scaling::new(&problem);
        let calls = AtomicUsize::new(0);
        let evaluator = InlineEvaluator::new(|x: &[f64]| {
            calls.fetch_add(1, Ordering::SeqCst);
            EvalOutcome::Value(x[0] + x[1])
        });
        let mut conveyor = Conveyor::new(&evaluator, &scaling, 1e-9, true);
        let Offer::New(first) = conveyor.offer(trial(0, vec![0.5, 0.25])) else {
            panic!("an empty conveyor must ask for an evaluation");
        };
        conveyor.submit(first.point.clone(), vec![first]);
        assert!(matches!(
            conveyor.offer(trial(1, vec![0.5 + 1e-12, 0.25])),
            Offer::Merged
        ));
        let completion = block_on(conveyor.next_completion()).expect("one in flight");
        let ids: Vec<u64> = completion.waiters.iter().map(|t| t.id).collect();
        assert_eq!(ids, vec![0, 1]);
        assert_eq!(completion.outcome, EvalOutcome::Value(7.5));
        assert_eq!(completion.x, vec![5.0, 2.5]);
        match conveyor.offer(trial(2, vec![0.5, 0.25])) {
            Offer::Known(_, outcome) => assert_eq!(outcome, EvalOutcome::Value(7.5)),
            _ => panic!("an evaluated point must come from the cache"),
        }
        assert_eq!(calls.load(Ordering::SeqCst), 1);
        assert_eq!(
            (conveyor.evaluations, conveyor.merged, conveyor.cache_hits),
            (1, 1, 1)
        );
    }

    #[test]
    fn without_the_cache_every_point_is_evaluated() {
        let problem = Problem::new(vec![Variable::linear(0.0, 10.0); 2]).expect("valid");
        let scaling = Scaling::new(&problem);
        let evaluator = InlineEvaluator::new(|x: &[f64]| EvalOutcome::Value(x[0] + x[1]));
        let mut conveyor = Conveyor::new(&evaluator, &scaling, 1e-9, false);
        for id in 0..2 {
            let Offer::New(t) = conveyor.offer(trial(id, vec![0.5, 0.25])) else {
                panic!("without the cache a point in flight is evaluated again");
            };
            conveyor.submit(t.point.clone(), vec![t]);
        }
        while block_on(conveyor.next_completion()).is_some() {}
        assert!(matches!(
            conveyor.offer(trial(2, vec![0.5, 0.25])),
            Offer::New(_)
        ));
        assert_eq!((conveyor.merged, conveyor.cache_hits), (0, 0));
    }
}
