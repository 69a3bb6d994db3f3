//! `clothfit-coordinator`: the coordinator core of clothfit.
//!
//! For now this is the optimiser that the two-layer fit is built on: [`apps`], an asynchronous
//! parallel pattern search (APPS, Kolda 2005 / HOPSPACK) over bounded, optionally log-scaled
//! variables. It is generic over an async [`apps::Evaluator`], so the in-process
//! [`apps::LocalEvaluator`] (a thread pool) and a future gRPC worker pool plug in the same way.
//!
//! - [`apps::Problem`] / [`apps::Variable`]: what is searched (bounds, log scaling, start, steps).
//! - [`apps::AppsConfig`]: how it is searched (steps, tolerances, budget, determinism).
//! - [`apps::Apps`]: runs the search against an evaluator and returns an [`apps::AppsResult`].
//!
//! [`cli`] is the coordinator's command line, run by the `clothfit-coordinator` binary and by
//! `clothfit coordinator`.
//!
//! ```
//! use clothfit_coordinator::apps::{Apps, AppsConfig, EvalOutcome, InlineEvaluator, Problem, Variable};
//!
//! let problem = Problem::new(vec![Variable::linear(-5.0, 5.0); 2])?;
//! let objective = InlineEvaluator::new(|x: &[f64]| {
//!     EvalOutcome::Value((x[0] - 1.0).powi(2) + (x[1] + 2.0).powi(2))
//! });
//! let config = AppsConfig { step_tolerance: 1e-4, ..AppsConfig::default() };
//! let result = futures::executor::block_on(Apps::new(problem, config)?.run(&objective))?;
//! assert!((result.best_x[0] - 1.0).abs() < 1e-2 && (result.best_x[1] + 2.0).abs() < 1e-2);
//! # Ok::<(), clothfit_coordinator::apps::AppsError>(())
//! ```

pub mod apps;
pub mod cli;
pub mod fit;
pub mod service;
