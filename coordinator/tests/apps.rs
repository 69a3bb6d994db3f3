//! The APPS optimiser on functions with known minima, and its contracts: bounds, log scaling,
//! failures, the cache, determinism across thread counts, stops, progress and nested pools.

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use clothfit_coordinator::apps::{
    Apps, AppsConfig, AppsError, AppsResult, EvalOutcome, Evaluator, InlineEvaluator,
    LocalEvaluator, Problem, Progress, StopReason, Variable, WorkerPool,
};
use futures::executor::block_on;

/// Runs a search to completion on the calling thread.
fn solve<E: Evaluator>(variables: Vec<Variable>, config: AppsConfig, evaluator: &E) -> AppsResult {
    let problem = Problem::new(variables).expect("test problems are valid");
    let mut apps = Apps::new(problem, config).expect("test configs are valid");
    block_on(apps.run(evaluator)).expect("the search finds a finite value")
}

/// Largest error from `expected` in scaled units (fractions of each variable's range).
fn scaled_error(result: &AppsResult, variables: &[Variable], expected: &[f64]) -> f64 {
    let scale = |v: &Variable, x: f64| {
        if v.log {
            (libm::log10(x) - libm::log10(v.lower)) / (libm::log10(v.upper) - libm::log10(v.lower))
        } else {
            (x - v.lower) / (v.upper - v.lower)
        }
    };
    variables
        .iter()
        .zip(result.best_x.iter().zip(expected))
        .map(|(v, (&x, &e))| (scale(v, x) - scale(v, e)).abs())
        .fold(0.0, f64::max)
}

fn assert_near(
    name: &str,
    result: &AppsResult,
    variables: &[Variable],
    expected: &[f64],
    bound: f64,
) {
    let error = scaled_error(result, variables, expected);
    assert!(
        error <= bound,
        "{name}: scaled error {error:.3e} > {bound:.3e}; best {:?} (f = {:.3e}) after {} evaluations, stop {:?}",
        result.best_x,
        result.best_value,
        result.evaluations,
        result.stop
    );
}

fn quadratic(centre: &'static [f64]) -> impl Fn(&[f64]) -> EvalOutcome + Send + Sync {
    move |x: &[f64]| {
        let f = x
            .iter()
            .zip(centre)
            .enumerate()
            .map(|(i, (x, c))| (i as f64 + 1.0) * (x - c).powi(2))
            .sum();
        EvalOutcome::Value(f)
    }
}

fn rosenbrock(x: &[f64]) -> EvalOutcome {
    EvalOutcome::Value(
        x.windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum(),
    )
}

fn tolerance(step_tolerance: f64) -> AppsConfig {
    AppsConfig {
        step_tolerance,
        ..AppsConfig::default()
    }
}

#[test]
fn shifted_quadratic_2d_and_4d_on_a_thread_pool() {
    const CENTRE: &[f64] = &[1.3, -0.7, 2.1, 0.4];
    for n in [2, 4] {
        let variables = vec![Variable::linear(-3.0, 3.0); n];
        let evaluator = LocalEvaluator::new(2, quadratic(CENTRE)).expect("pool starts");
        let config = tolerance(1e-4);
        let result = solve(variables.clone(), config.clone(), &evaluator);
        assert_eq!(result.stop, StopReason::StepTolerance);
        assert_near(
            &format!("quadratic {n}-D"),
            &result,
            &variables,
            &CENTRE[..n],
            2.0 * config.step_tolerance,
        );
        assert_eq!(
            result.abandoned + result.history.last().map_or(0, |h| h.evaluation),
            result.evaluations
        );
    }
}

#[test]
fn rosenbrock_2d_and_6d_from_away_from_the_minimum() {
    // Compass search stops when no axis step of size Δ gives a sufficient decrease; along
    // Rosenbrock's curved valley (Hessian condition ≈ 2500 at the minimum) that leaves an x
    // error of a few hundred Δ, so the bound is that multiple of the tolerance, and the value
    // is checked too.
    for (n, start) in [(2, -1.2), (6, -0.5)] {
        let variables = vec![Variable::linear(-2.0, 2.0).with_start(start); n];
        let config = AppsConfig {
            max_evaluations: Some(1_000_000),
            ..tolerance(1e-7)
        };
        let result = solve(
            variables.clone(),
            config.clone(),
            &InlineEvaluator::new(rosenbrock),
        );
        assert_eq!(
            result.stop,
            StopReason::StepTolerance,
            "{n}-D after {} evaluations",
            result.evaluations
        );
        assert!(
            result.best_value < 1e-7,
            "{n}-D Rosenbrock ended at f = {:.3e}",
            result.best_value
        );
        assert_near(
            &format!("rosenbrock {n}-D"),
            &result,
            &variables,
            &vec![1.0; n],
            2000.0 * config.step_tolerance,
        );
    }
}

#[test]
fn minimum_on_a_bound_is_reached_exactly() {
    let variables = vec![
        Variable::linear(-1.0, 1.0),
        Variable::linear(-1.0, 1.0),
        Variable::linear(0.0, 5.0),
    ];
    let objective = |x: &[f64]| {
        EvalOutcome::Value((x[0] - 2.0).powi(2) + (x[1] + 3.0).powi(2) + (x[2] - 1.0).powi(2))
    };
    let config = tolerance(1e-4);
    let result = solve(
        variables.clone(),
        config.clone(),
        &InlineEvaluator::new(objective),
    );
    assert_near(
        "corner",
        &result,
        &variables,
        &[1.0, -1.0, 1.0],
        2.0 * config.step_tolerance,
    );
    // Trials are clipped onto the bound, so the bound itself is evaluated.
    assert_eq!(
        (result.best_x[0], result.best_x[1]),
        (1.0, -1.0),
        "{:?}",
        result.best_x
    );
}

#[test]
fn log_scaled_variable_spanning_six_decades() {
    let seen_out_of_bounds = Arc::new(AtomicUsize::new(0));
    let seen = Arc::clone(&seen_out_of_bounds);
    let variables = vec![Variable::log10(1e-6, 1.0), Variable::linear(-1.0, 1.0)];
    let bounds = variables.clone();
    let objective = move |x: &[f64]| {
        if x.iter()
            .zip(&bounds)
            .any(|(x, v)| !(v.lower..=v.upper).contains(x))
        {
            seen.fetch_add(1, Ordering::SeqCst);
        }
        EvalOutcome::Value((libm::log10(x[0]) + 3.0).powi(2) + (x[1] - 0.25).powi(2))
    };
    let config = tolerance(1e-4);
    let result = solve(
        variables.clone(),
        config.clone(),
        &LocalEvaluator::new(2, objective).expect("pool starts"),
    );
    assert_near(
        "log variable",
        &result,
        &variables,
        &[1e-3, 0.25],
        2.0 * config.step_tolerance,
    );
    let decades = (libm::log10(result.best_x[0]) + 3.0).abs();
    assert!(
        decades < 6.0 * 2.0 * config.step_tolerance,
        "off by {decades:.3e} decades"
    );
    assert_eq!(
        seen_out_of_bounds.load(Ordering::SeqCst),
        0,
        "the objective saw points outside the bounds"
    );
}

#[test]
fn failures_in_part_of_the_domain_are_avoided_and_recorded() {
    // Valid only for x ≥ 0; the unconstrained minimum (-0.5, 0.3) is in the failing part, so
    // the minimum of the valid part is (0, 0.3), on the edge of the failures.
    let variables = vec![
        Variable::linear(-1.0, 1.0).with_start(0.8),
        Variable::linear(-1.0, 1.0).with_start(-0.5),
    ];
    let objective = |x: &[f64]| {
        if x[0] < 0.0 {
            EvalOutcome::failed(format!("simulation diverged at x = {}", x[0]))
        } else if x[1] > 0.9 {
            EvalOutcome::Value(f64::NAN)
        } else {
            EvalOutcome::Value((x[0] + 0.5).powi(2) + (x[1] - 0.3).powi(2))
        }
    };
    let config = tolerance(1e-4);
    let result = solve(
        variables.clone(),
        config.clone(),
        &InlineEvaluator::new(objective),
    );
    assert_near(
        "failing region",
        &result,
        &variables,
        &[0.0, 0.3],
        2.0 * config.step_tolerance,
    );
    assert!(
        result.best_x[0] >= 0.0,
        "the best point {:?} is a failure",
        result.best_x
    );
    assert!(
        !result.failures.is_empty(),
        "the search never probed the failing region"
    );
    for failure in &result.failures {
        let expected = if failure.x[0] < 0.0 {
            "diverged"
        } else {
            "non-finite"
        };
        assert!(failure.reason.contains(expected), "{failure:?}");
    }
}

#[test]
fn a_panicking_objective_is_a_failed_evaluation() {
    let variables = vec![Variable::linear(-1.0, 1.0); 2];
    let objective = |x: &[f64]| {
        assert!(x[0] <= 0.4, "cannot simulate x = {}", x[0]);
        EvalOutcome::Value((x[0] - 0.2).powi(2) + x[1].powi(2))
    };
    let config = tolerance(1e-3);
    let result = solve(
        variables.clone(),
        config.clone(),
        &LocalEvaluator::new(2, objective).expect("pool starts"),
    );
    assert_near(
        "panicking objective",
        &result,
        &variables,
        &[0.2, 0.0],
        2.0 * config.step_tolerance,
    );
    assert!(
        result
            .failures
            .iter()
            .any(|f| f.reason.contains("panicked") && f.reason.contains("cannot simulate")),
        "{:?}",
        result.failures
    );
}

#[test]
fn all_failures_is_an_error_not_a_best_point() {
    let problem = Problem::new(vec![Variable::linear(0.0, 1.0)]).expect("valid");
    let mut apps = Apps::new(problem, AppsConfig::default()).expect("valid");
    let err = block_on(apps.run(&InlineEvaluator::new(|_: &[f64]| {
        EvalOutcome::failed("always")
    })))
    .expect_err("nothing finite to report");
    match err {
        AppsError::NoFiniteValue {
            evaluations,
            failures,
            last_reason,
        } => {
            assert_eq!(evaluations, failures);
            assert_eq!(last_reason.as_deref(), Some("always"));
        }
        other => panic!("expected NoFiniteValue, got {other:?}"),
    }
}

#[test]
fn the_cache_never_evaluates_a_point_twice() {
    let calls: Arc<Mutex<Vec<Vec<f64>>>> = Arc::default();
    let log = Arc::clone(&calls);
    let objective = move |x: &[f64]| {
        log.lock()
            .expect("no panics while holding the log")
            .push(x.to_vec());
        quadratic(&[0.3, -0.6, 0.1])(x)
    };
    let variables = vec![Variable::linear(-1.0, 1.0); 3];
    for deterministic in [false, true] {
        calls.lock().expect("unpoisoned").clear();
        let config = AppsConfig {
            deterministic,
            ..tolerance(1e-3)
        };
        let evaluator = LocalEvaluator::new(3, objective.clone()).expect("pool starts");
        let result = solve(variables.clone(), config, &evaluator);
        let points = calls.lock().expect("unpoisoned").clone();
        let calls_made = points.len() as u64;
        if deterministic {
            assert_eq!(
                calls_made, result.evaluations,
                "evaluations must count calls"
            );
        } else {
            // The asynchronous search stops with evaluations in flight: a pool thread may
            // have started one (and logged it) that the result no longer counts.
            assert!(
                (result.evaluations..=result.evaluations + 3).contains(&calls_made),
                "{calls_made} calls for {} evaluations",
                result.evaluations
            );
        }
        assert!(
            result.cache_hits > 0,
            "compass search revisits points; the cache should answer them"
        );
        let mut sorted = points.clone();
        sorted.sort_by(|a, b| a.partial_cmp(b).expect("finite points"));
        for pair in sorted.windows(2) {
            assert!(
                pair[0] != pair[1],
                "evaluated twice: {:?} (deterministic: {deterministic})",
                pair[0]
            );
        }
    }
}

/// With the cache off a deterministic search takes the same path, every revisit evaluated
/// again: the same answer at the cost of the hits the cache would have answered.
#[test]
fn without_the_cache_the_search_is_the_same_at_more_evaluations() {
    let variables = vec![Variable::linear(-1.0, 1.0); 3];
    let run = |cache: bool| {
        let config = AppsConfig {
            deterministic: true,
            cache,
            ..tolerance(1e-3)
        };
        solve(
            variables.clone(),
            config,
            &InlineEvaluator::new(quadratic(&[0.3, -0.6, 0.1])),
        )
    };
    let (cached, uncached) = (run(true), run(false));
    assert!(cached.cache_hits > 0);
    assert_eq!(uncached.cache_hits, 0);
    assert_eq!(uncached.best_x, cached.best_x);
    assert_eq!(uncached.best_value.to_bits(), cached.best_value.to_bits());
    assert!(
        uncached.evaluations > cached.evaluations,
        "{} evaluations without the cache, {} with it",
        uncached.evaluations,
        cached.evaluations
    );
}

/// Deterministic mode's results must not depend on scheduling: each evaluation sleeps for a
/// point-dependent time so results come back in a different order for each thread count.
#[test]
fn deterministic_mode_is_bit_identical_for_1_2_and_8_threads() {
    let jittery = |x: &[f64]| {
        let mut hasher = DefaultHasher::new();
        x.iter().for_each(|v| v.to_bits().hash(&mut hasher));
        std::thread::sleep(Duration::from_micros(hasher.finish() % 300));
        rosenbrock(x)
    };
    let variables = vec![Variable::linear(-2.0, 2.0).with_start(0.5); 4];
    let config = AppsConfig {
        deterministic: true,
        max_concurrent: Some(6),
        seed: 7,
        ..tolerance(1e-3)
    };
    let runs: Vec<(usize, AppsResult)> = [1, 2, 8]
        .into_iter()
        .map(|threads| {
            let evaluator = LocalEvaluator::new(threads, jittery).expect("pool starts");
            (
                threads,
                solve(variables.clone(), config.clone(), &evaluator),
            )
        })
        .collect();
    let fingerprint = |r: &AppsResult| {
        let bits: Vec<u64> = r.best_x.iter().map(|x| x.to_bits()).collect();
        (
            bits,
            r.best_value.to_bits(),
            r.evaluations,
            r.cache_hits,
            r.merged,
            r.stop,
        )
    };
    let (_, reference) = &runs[0];
    assert!(
        reference.evaluations > 100,
        "too short a run to show anything: {}",
        reference.evaluations
    );
    for (threads, run) in &runs[1..] {
        assert_eq!(
            fingerprint(run),
            fingerprint(reference),
            "{threads} threads differ from 1 thread: {:?} f = {} ({} evaluations) vs {:?} f = {} ({})",
            run.best_x,
            run.best_value,
            run.evaluations,
            reference.best_x,
            reference.best_value,
            reference.evaluations
        );
    }
}

#[test]
fn max_evaluations_stops_at_the_budget() {
    let variables = vec![Variable::linear(-2.0, 2.0).with_start(-1.2); 2];
    for deterministic in [false, true] {
        let config = AppsConfig {
            max_evaluations: Some(50),
            deterministic,
            ..tolerance(1e-6)
        };
        let evaluator = LocalEvaluator::new(2, rosenbrock).expect("pool starts");
        let result = solve(variables.clone(), config, &evaluator);
        assert_eq!(
            result.stop,
            StopReason::MaxEvaluations,
            "deterministic: {deterministic}"
        );
        assert_eq!(result.evaluations, 50, "deterministic: {deterministic}");
        assert_eq!(result.abandoned, 0, "paid-for evaluations are awaited");
    }
}

#[test]
fn objective_target_stops_early() {
    let variables = vec![Variable::linear(-3.0, 3.0); 4];
    let full = solve(
        variables.clone(),
        tolerance(1e-5),
        &InlineEvaluator::new(quadratic(&[1.0, 2.0, -1.0, 0.5])),
    );
    let config = AppsConfig {
        objective_target: Some(1e-2),
        ..tolerance(1e-5)
    };
    let early = solve(
        variables,
        config,
        &InlineEvaluator::new(quadratic(&[1.0, 2.0, -1.0, 0.5])),
    );
    assert_eq!(early.stop, StopReason::ObjectiveTarget);
    assert!(early.best_value <= 1e-2, "stopped at {}", early.best_value);
    assert!(
        early.evaluations < full.evaluations,
        "target run used {} evaluations, full run {}",
        early.evaluations,
        full.evaluations
    );
}

#[test]
fn warm_start_with_small_steps_needs_few_evaluations() {
    const CENTRE: &[f64] = &[0.31, -0.42, 0.77];
    let cold_vars = vec![Variable::linear(-1.0, 1.0); 3];
    let warm_vars: Vec<Variable> = CENTRE
        .iter()
        .map(|&c| {
            Variable::linear(-1.0, 1.0)
                .with_start(c + 0.01)
                .with_initial_step(0.01)
        })
        .collect();
    let config = tolerance(1e-4);
    let cold = solve(
        cold_vars,
        config.clone(),
        &InlineEvaluator::new(quadratic(CENTRE)),
    );
    let warm = solve(
        warm_vars.clone(),
        config.clone(),
        &InlineEvaluator::new(quadratic(CENTRE)),
    );
    assert_near(
        "warm start",
        &warm,
        &warm_vars,
        CENTRE,
        2.0 * config.step_tolerance,
    );
    assert!(
        2 * warm.evaluations < cold.evaluations,
        "warm start used {} evaluations, cold start {}",
        warm.evaluations,
        cold.evaluations
    );
}

#[test]
fn progress_and_history_report_a_non_increasing_best() {
    let reports: Arc<Mutex<Vec<Progress>>> = Arc::default();
    let sink = Arc::clone(&reports);
    let problem = Problem::new(vec![Variable::linear(-2.0, 2.0); 3]).expect("valid");
    let mut apps = Apps::new(problem, tolerance(1e-3))
        .expect("valid")
        .with_progress(move |p| sink.lock().expect("unpoisoned").push(p.clone()));
    let evaluator = LocalEvaluator::new(2, rosenbrock).expect("pool starts");
    let result = block_on(apps.run(&evaluator)).expect("finite");
    let reports = reports.lock().expect("unpoisoned");
    assert!(
        reports.len() as u64 >= result.evaluations - result.abandoned,
        "{} reports",
        reports.len()
    );
    for pair in reports.windows(2) {
        assert!(pair[1].evaluations >= pair[0].evaluations, "{pair:?}");
        assert!(pair[1].best_value <= pair[0].best_value, "{pair:?}");
    }
    let first = result
        .history
        .first()
        .expect("the start point is in the history");
    assert_eq!(first.evaluation, 1);
    for pair in result.history.windows(2) {
        assert!(
            pair[1].best_value <= pair[0].best_value && pair[1].elapsed >= pair[0].elapsed,
            "{pair:?}"
        );
    }
    assert_eq!(
        result.history.last().map(|h| h.best_value),
        Some(result.best_value)
    );
}

/// An outer search whose every evaluation runs an inner search, on the outer's own pool and
/// on a second one. Runs on a helper thread so a deadlock fails the test instead of hanging.
#[test]
fn nested_searches_on_shared_pools_do_not_deadlock() {
    let (done, finished) = mpsc::channel();
    std::thread::spawn(move || {
        let outer_pool = WorkerPool::new(2).expect("pool starts");
        let other_pool = WorkerPool::new(1).expect("pool starts");
        let mut results = Vec::new();
        for inner_pool in [outer_pool.clone(), other_pool] {
            // f(a) = min_b (b − a)² + (a − 1)² = (a − 1)², found by the inner search.
            let objective = move |x: &[f64]| {
                let a = x[0];
                let inner = LocalEvaluator::with_pool(inner_pool.clone(), move |y: &[f64]| {
                    EvalOutcome::Value((y[0] - a).powi(2) + (a - 1.0).powi(2))
                });
                let problem = Problem::new(vec![Variable::linear(-4.0, 4.0)]).expect("valid");
                let mut apps = Apps::new(problem, tolerance(1e-4)).expect("valid");
                match block_on(apps.run(&inner)) {
                    Ok(r) => EvalOutcome::Value(r.best_value),
                    Err(e) => EvalOutcome::failed(e.to_string()),
                }
            };
            let outer = LocalEvaluator::with_pool(outer_pool.clone(), objective);
            let config = AppsConfig {
                max_concurrent: Some(4),
                ..tolerance(1e-3)
            };
            results.push(solve(vec![Variable::linear(-4.0, 4.0)], config, &outer));
        }
        let _ = done.send(results);
    });
    let results = finished
        .recv_timeout(Duration::from_secs(20))
        .expect("nested searches deadlocked (no result within 20 s)");
    for result in &results {
        assert!(
            (result.best_x[0] - 1.0).abs() <= 8.0 * 2e-3,
            "outer best {:?}",
            result.best_x
        );
        assert!(result.failures.is_empty(), "{:?}", result.failures);
    }
}

#[test]
fn asynchronous_mode_uses_all_threads() {
    // Eight 20 ms evaluations at a time on eight threads take about 20 ms per wave, not 160.
    let variables = vec![Variable::linear(-1.0, 1.0); 4];
    let slow = |x: &[f64]| {
        std::thread::sleep(Duration::from_millis(20));
        quadratic(&[0.5, 0.5, 0.5, 0.5])(x)
    };
    let config = AppsConfig {
        max_evaluations: Some(41),
        ..AppsConfig::default()
    };
    let started = Instant::now();
    let result = solve(
        variables,
        config,
        &LocalEvaluator::new(8, slow).expect("pool starts"),
    );
    let elapsed = started.elapsed();
    let serial = Duration::from_millis(20) * result.evaluations as u32;
    assert!(
        elapsed < serial / 2,
        "{} evaluations took {elapsed:?}; serially {serial:?}",
        result.evaluations
    );
}

#[test]
fn the_search_future_is_send() {
    fn assert_send<T: Send>(_: &T) {}
    let problem = Problem::new(vec![Variable::linear(0.0, 1.0)]).expect("valid");
    let mut apps = Apps::new(problem, AppsConfig::default()).expect("valid");
    let evaluator =
        LocalEvaluator::new(1, |x: &[f64]| EvalOutcome::Value(x[0])).expect("pool starts");
    let future = apps.run(&evaluator);
    assert_send(&future);
    let result = block_on(future).expect("finite");
    assert_eq!(result.best_x, vec![0.0]);
}
