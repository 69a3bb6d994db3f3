//! One frame of an inner fit as a unit of work that can run anywhere: the inner search's
//! evaluation, run here on the calling thread or sent to a remote worker.

use std::future::Future;
use std::sync::{Arc, Mutex, OnceLock};

use clothfit_cloth::dynamics::ClothState;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::{FrameEvaluator, Observations};
use clothfit_cloth::scene::Scene;

/// A state an inner fit steps from: the cloth at the end of one frame.
#[derive(Debug)]
pub struct StartState {
    pub state: ClothState,
    /// Its id on the wire, made once by whoever needs it first.
    pub id: OnceLock<String>,
    /// Its digest in a step memo ([`super::StepMemo`]), made once likewise.
    pub digest: OnceLock<[u8; 32]>,
}

impl StartState {
    pub fn new(state: ClothState) -> Arc<StartState> {
        Arc::new(StartState {
            state,
            id: OnceLock::new(),
            digest: OnceLock::new(),
        })
    }
}

/// Simulate `frame` from `start` (frame − 1's state) with the driven points at `targets`, and
/// score it.
#[derive(Clone, Debug)]
pub struct FrameStep {
    pub frame: u32,
    pub start: Arc<StartState>,
    pub targets: Vec<Vec3>,
    /// Also simulate and score frame + 1 from the reached state with the driven points here.
    pub lookahead: Option<Vec<Vec3>>,
    /// Skip the look-ahead when the step's own error is at least this: the search's best
    /// scores lower, so the trial loses whatever the next frame adds.
    pub lookahead_bound: Option<f64>,
    /// Return the reached state.
    pub keep_state: bool,
}

/// What a step found.
#[derive(Clone, Debug, PartialEq)]
pub struct StepValue {
    /// Fit error at the step's frame.
    pub error: f64,
    /// Fit error at the next frame, when a look-ahead was asked for and not skipped.
    pub lookahead_error: Option<f64>,
    /// The reached state, when asked for.
    pub reached: Option<ClothState>,
    /// One-frame simulations run for it: none when a memo knew it ([`super::StepMemo`]).
    pub simulated: u32,
}

impl StepValue {
    /// The value of a step that was simulated: its own frame and, when scored, its
    /// look-ahead's.
    pub fn ran(error: f64, lookahead_error: Option<f64>, reached: Option<ClothState>) -> Self {
        StepValue {
            error,
            simulated: 1 + u32::from(lookahead_error.is_some()),
            lookahead_error,
            reached,
        }
    }
}

/// Whether a step whose own frame scored `error` skips its look-ahead under `bound`.
pub fn skips_lookahead(error: f64, bound: Option<f64>) -> bool {
    bound.is_some_and(|bound| error >= bound)
}

/// Runs the steps of one fabric's inner fit. An `Err` is a step that could not be simulated
/// (the search treats it as worse than any value), with the reason.
pub trait FrameStepper: Send + Sync {
    fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send;
}

/// Runs a step with `evaluator` (made for the step's scene, fabric and pose).
pub fn run_step(
    evaluator: &mut FrameEvaluator,
    frame: u32,
    start: &ClothState,
    targets: &[Vec3],
    lookahead: Option<&[Vec3]>,
    lookahead_bound: Option<f64>,
    keep_state: bool,
) -> Result<StepValue, String> {
    let error = evaluator
        .evaluate(frame, start, targets)
        .map_err(|e| e.to_string())?;
    let reached = keep_state.then(|| evaluator.state().clone());
    let lookahead_error = match lookahead.filter(|_| !skips_lookahead(error, lookahead_bound)) {
        Some(next) => {
            let reached = evaluator.state().clone();
            Some(
                evaluator
                    .evaluate(frame + 1, &reached, next)
                    .map_err(|e| e.to_string())?,
            )
        }
        None => None,
    };
    Ok(StepValue::ran(error, lookahead_error, reached))
}

/// Runs steps on the calling thread, one at a time.
pub struct LocalSteps {
    evaluator: Mutex<FrameEvaluator>,
}

impl LocalSteps {
    pub fn new(
        scene: &Scene,
        fabric: &Fabric,
        pose: &Pose,
        observations: &Arc<Observations>,
    ) -> LocalSteps {
        LocalSteps::from(FrameEvaluator::new(
            scene,
            fabric,
            pose,
            Arc::clone(observations),
        ))
    }
}

impl From<FrameEvaluator> for LocalSteps {
    /// Steps run with `evaluator` (made for the steps' scene, fabric and pose).
    fn from(evaluator: FrameEvaluator) -> LocalSteps {
        LocalSteps {
            evaluator: Mutex::new(evaluator),
        }
    }
}

impl FrameStepper for LocalSteps {
    fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
        // A poisoned lock still holds a valid evaluator: each step restores its whole state.
        let mut evaluator = self.evaluator.lock().unwrap_or_else(|p| p.into_inner());
        std::future::ready(run_step(
            &mut evaluator,
            step.frame,
            &step.start.state,
            &step.targets,
            step.lookahead.as_deref(),
            step.lookahead_bound,
            step.keep_state,
        ))
    }
}
