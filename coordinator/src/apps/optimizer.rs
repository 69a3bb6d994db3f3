//! The public entry point: a configured search, run against an evaluator.

use super::scaling::Scaling;
use super::search::{Search, Start};
use super::{AppsConfig, AppsError, AppsResult, Evaluator, Problem, Progress};

type ProgressCallback = Box<dyn FnMut(&Progress) + Send>;

/// An asynchronous parallel pattern search over a [`Problem`], configured by [`AppsConfig`].
///
/// [`Apps::run`] drives any [`Evaluator`]; the returned future is `Send`, so it can run on a
/// tokio runtime or under `futures::executor::block_on` alike.
pub struct Apps {
    problem: Problem,
    config: AppsConfig,
    progress: Option<ProgressCallback>,
}

impl std::fmt::Debug for Apps {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Apps")
            .field("problem", &self.problem)
            .field("config", &self.config)
            .field("progress", &self.progress.is_some())
            .finish()
    }
}

impl Apps {
    /// Checks the configuration; the problem was checked when it was built.
    pub fn new(problem: Problem, config: AppsConfig) -> Result<Self, AppsError> {
        config.validate()?;
        Ok(Self {
            problem,
            config,
            progress: None,
        })
    }

    /// Calls `callback` after every finished evaluation (in deterministic mode, after every
    /// wave), for progress bars. Forward to a channel for another thread or task.
    #[must_use]
    pub fn with_progress(mut self, callback: impl FnMut(&Progress) + Send + 'static) -> Self {
        self.progress = Some(Box::new(callback));
        self
    }

    /// The problem being searched.
    pub fn problem(&self) -> &Problem {
        &self.problem
    }

    /// The configuration in use.
    pub fn config(&self) -> &AppsConfig {
        &self.config
    }

    /// Searches from the start point until every step is below the tolerance, the budget is
    /// spent, or the target is reached. Fails only if no evaluation returned a finite value.
    pub async fn run<E: Evaluator>(&mut self, evaluator: &E) -> Result<AppsResult, AppsError> {
        let scaling = Scaling::new(&self.problem);
        let start = self.start(&scaling);
        Search::new(
            &self.config,
            &scaling,
            evaluator,
            &start,
            self.progress.as_deref_mut(),
        )
        .run()
        .await
    }

    fn start(&self, scaling: &Scaling) -> Start {
        let variables = self.problem.variables();
        let given: Vec<f64> = variables
            .iter()
            .map(|v| v.start.unwrap_or(v.lower))
            .collect();
        let point = scaling
            .to_scaled(&given)
            .into_iter()
            .zip(variables)
            .map(|(u, v)| if v.start.is_some() { u } else { 0.5 })
            .collect();
        let steps = variables
            .iter()
            .map(|v| v.initial_step.unwrap_or(self.config.initial_step))
            .collect();
        Start { point, steps }
    }
}
