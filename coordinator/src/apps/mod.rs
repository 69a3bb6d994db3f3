//! Asynchronous parallel pattern search (APPS) over bounded variables, generic over an async evaluator.
//!
//! The search works in a scaled space where every variable spans `[0, 1]` (linearly, or in
//! log10 for [`Variable::log10`]), so one step size and one tolerance fit all variables. Its
//! pieces follow HOPSPACK: a `GssIterator` (best point, compass directions and their steps), a
//! `Conveyor` (evaluations in flight, merged duplicates) and a `Cache` (evaluated points).

mod apps_result;
mod cache;
mod config;
mod conveyor;
mod error;
mod eval_outcome;
mod evaluator;
mod gss_iterator;
mod inline_evaluator;
mod local_evaluator;
mod optimizer;
mod problem;
mod progress;
mod scaling;
mod search;
mod variable;
mod worker_pool;

pub use apps_result::{AppsResult, FailedEvaluation, HistoryEntry, StopReason};
pub use config::AppsConfig;
pub use error::AppsError;
pub use eval_outcome::EvalOutcome;
pub use evaluator::Evaluator;
pub use inline_evaluator::InlineEvaluator;
pub use local_evaluator::LocalEvaluator;
pub use optimizer::Apps;
pub use problem::Problem;
pub use progress::Progress;
pub use variable::Variable;
pub use worker_pool::WorkerPool;
