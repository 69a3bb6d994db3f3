//! Asynchronous parallel pattern search (APPS) over bounded variables, generic over an async evaluator.
//!
//! The search works in a scaled space where every variable spans `[0, 1]` (linearly, or in
//! log10 for [`Variable::log10`]), so one step size and one tolerance fit all variables. Its
//! pieces follow HOPSPACK: a `GssIterator` (best point, compass directions and their steps), a
//! `Conveyor` (evaluations in flight, merged duplicates) and a `Cache` (evaluated points).
//!
//! The rules, per direction `±eᵢ` with step `Δ`:
//! - a trial is `best ± Δ·eᵢ` clipped to the bounds; one fully blocked by a bound fails at once;
//! - any returned trial with `f < f_best − α·Δ²` becomes the best, and every direction then
//!   restarts with that trial's `Δ` (at least [`AppsConfig::minimum_step`]), as in HOPSPACK;
//! - a failed trial whose parent is still the best scales its direction's step by `θ`
//!   ([`AppsConfig::contraction`], 0.5); one from an older best is discarded; a direction
//!   below the step tolerance stops generating;
//! - failures and non-finite values never win; the search ends when every step is below the
//!   tolerance, at the evaluation budget, or at the objective target.
//!
//! Asynchronous mode refills the conveyor after every result. Deterministic mode
//! ([`AppsConfig::deterministic`]) generates a wave of trials, waits for all of them and folds
//! them in generation order, so its answer does not depend on how fast evaluations return.

mod apps_result;
mod cache;
mod config;
mod conveyor;
mod error;
mod eval_outcome;
mod evaluator;
mod failed_evaluation;
mod gss_iterator;
mod history_entry;
mod inline_evaluator;
mod local_evaluator;
mod optimizer;
mod problem;
mod progress;
mod scaling;
mod search;
mod stop_reason;
mod variable;
mod worker_pool;

pub use apps_result::AppsResult;
pub use config::AppsConfig;
pub use error::AppsError;
pub use eval_outcome::EvalOutcome;
pub use evaluator::Evaluator;
pub use failed_evaluation::FailedEvaluation;
pub use history_entry::HistoryEntry;
pub use inline_evaluator::InlineEvaluator;
pub use local_evaluator::LocalEvaluator;
pub use optimizer::Apps;
pub use problem::Problem;
pub use progress::{Incumbent, Progress};
pub use stop_reason::StopReason;
pub use variable::Variable;
pub use worker_pool::WorkerPool;
