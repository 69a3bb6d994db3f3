//! One frame of an inner fit as a unit of work that can run anywhere: the inner search's
//! evaluation, run here on the calling thread or sent to a remote worker.

use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex, OnceLock};
use std::task::{Context, Poll};
use std::thread::{self, ThreadId};

use clothfit_cloth::dynamics::ClothState;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::{FrameEvaluator, Observations};
use clothfit_cloth::scene::Scene;

use crate::apps::WorkerPool;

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
    /// The reached state, when asked for, or when the step ran here, where it costs a copy
    /// (a frame's search keeps its trials' states, so that its winner need not be run again).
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
    let lookahead = lookahead.filter(|_| !skips_lookahead(error, lookahead_bound));
    // The look-ahead starts from a copy of the reached state, which is then the one kept.
    let reached = (keep_state || lookahead.is_some()).then(|| evaluator.state().clone());
    let lookahead_error = match (lookahead, &reached) {
        (Some(next), Some(reached)) => Some(
            evaluator
                .evaluate(frame + 1, reached, next)
                .map_err(|e| e.to_string())?,
        ),
        _ => None,
    };
    Ok(StepValue::ran(
        error,
        lookahead_error,
        reached.filter(|_| keep_state),
    ))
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
        std::future::ready(evaluator.run(&step))
    }
}

/// Runs a trial's steps as jobs of a pool that may also run whole trials, so that a wave's
/// steps share the pool's free threads: when fewer trials run than there are threads (a lone
/// pilot fit, the last candidate of an outer wave) their steps still use every core. A pool
/// thread waiting on a step still queued runs it itself, so steps never wait for trials.
pub struct PooledSteps<E = FrameEvaluator> {
    pool: WorkerPool,
    evaluators: Arc<Evaluators<E>>,
}

/// What runs a step: a trial's frame evaluator (or, in tests, a stand-in).
pub trait StepEvaluator: Send + 'static {
    fn run(&mut self, step: &FrameStep) -> Result<StepValue, String>;
}

impl StepEvaluator for FrameEvaluator {
    /// Runs `step` and returns its reached state whether or not it asks for it: here that
    /// costs a copy, which lets a frame's search keep its winner's state instead of running
    /// the winner again.
    fn run(&mut self, step: &FrameStep) -> Result<StepValue, String> {
        run_step(
            self,
            step.frame,
            &step.start.state,
            &step.targets,
            step.lookahead.as_deref(),
            step.lookahead_bound,
            true,
        )
    }
}

/// A trial's evaluators not in use, each with the thread that last ran it, and how to make
/// another: one per step running at once.
struct Evaluators<E> {
    idle: Mutex<Vec<(ThreadId, E)>>,
    make: Box<dyn Fn() -> E + Send + Sync>,
}

impl<E> Evaluators<E> {
    /// The evaluator this thread ran last, whose buffers are still in its core's caches, or
    /// another idle one, or a new one.
    fn take(&self) -> E {
        let here = thread::current().id();
        let mut idle = self.idle.lock().unwrap_or_else(|p| p.into_inner());
        let mine = idle.iter().position(|(last, _)| *last == here);
        let taken = match mine {
            Some(k) => Some(idle.swap_remove(k).1),
            None => idle.pop().map(|(_, e)| e),
        };
        drop(idle);
        taken.unwrap_or_else(|| (self.make)())
    }

    /// A step restores the evaluator's whole state, so any idle one serves the next step.
    fn put(&self, evaluator: E) {
        let mut idle = self.idle.lock().unwrap_or_else(|p| p.into_inner());
        idle.push((thread::current().id(), evaluator));
    }
}

impl<E: StepEvaluator> PooledSteps<E> {
    /// Steps on `pool`'s threads with evaluators `make` gives (for the steps' scene, fabric
    /// and pose: every one must score a step alike).
    pub fn new(pool: WorkerPool, make: impl Fn() -> E + Send + Sync + 'static) -> Self {
        PooledSteps {
            pool,
            evaluators: Arc::new(Evaluators {
                idle: Mutex::new(Vec::new()),
                make: Box::new(make),
            }),
        }
    }
}

impl<E: StepEvaluator> FrameStepper for PooledSteps<E> {
    fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
        let evaluators = Arc::clone(&self.evaluators);
        // Queued now, when the search asks: the wave's other steps are asked before any is
        // awaited, so a free thread can take this one meanwhile.
        let job = self.pool.run(move || {
            let mut evaluator = evaluators.take();
            let value = evaluator.run(&step);
            evaluators.put(evaluator);
            value
        });
        async move {
            // Awaited on a pool thread, a job nobody has taken runs there at once: first let
            // the wave's other steps be queued (the search asks each when it first polls it).
            YieldOnce(false).await;
            job.await?
        }
    }
}

/// Pending once, woken at once: the caller's sibling futures get polled before this one goes on.
struct YieldOnce(bool);

impl Future for YieldOnce {
    type Output = ();

    fn poll(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<()> {
        if self.0 {
            return Poll::Ready(());
        }
        self.0 = true;
        cx.waker().wake_by_ref();
        Poll::Pending
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::AtomicBool;
    use std::sync::Condvar;
    use std::time::Duration;

    use super::super::{fit_frames_with, InnerConfig, Trial};
    use super::*;

    /// What the steps of one fit did.
    #[derive(Default)]
    struct Record {
        counts: Mutex<Counts>,
        changed: Condvar,
    }

    #[derive(Default)]
    struct Counts {
        /// Steps asked of the stepper, and started.
        asked: u32,
        started: u32,
        /// The most steps asked and not yet started when one started.
        most_queued: u32,
        running: u32,
        /// Whether two steps ever ran at once, and how many waited for that.
        overlapped: bool,
        waited: u32,
    }

    /// Counts the steps asked of `.0`.
    struct Asked<S>(S, Arc<Record>);

    impl<S: FrameStepper> FrameStepper for Asked<S> {
        fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
            self.1.counts.lock().unwrap().asked += 1;
            self.0.step(step)
        }
    }

    /// Scores a step by its targets' first coordinate. With `wait`, until two steps have run
    /// at once the first few each wait a while for another to start beside it.
    struct Recording {
        record: Arc<Record>,
        wait: bool,
    }

    impl StepEvaluator for Recording {
        fn run(&mut self, step: &FrameStep) -> Result<StepValue, String> {
            let record = &self.record;
            let mut counts = record.counts.lock().unwrap();
            counts.most_queued = counts.most_queued.max(counts.asked - counts.started);
            counts.started += 1;
            counts.running += 1;
            counts.overlapped |= counts.running > 1;
            record.changed.notify_all();
            if self.wait && !counts.overlapped && counts.waited < 3 {
                counts.waited += 1;
                let timeout = Duration::from_secs(2);
                let wait = record
                    .changed
                    .wait_timeout_while(counts, timeout, |c| !c.overlapped);
                counts = wait.unwrap().0;
            }
            counts.running -= 1;
            drop(counts);
            let lookahead_error = step.lookahead.as_ref().map(|at| at[0].x.abs());
            // A state kept stays where it started: the fit goes on, from rest.
            let reached = step.keep_state.then(|| step.start.state.clone());
            Ok(StepValue::ran(
                step.targets[0].x.abs(),
                lookahead_error,
                reached,
            ))
        }
    }

    /// A four-frame fit run on one of the threads of a pool of `threads`, with no other work.
    fn fit_on_pool(threads: usize, wait: bool) -> Arc<Record> {
        let frames = 4;
        let data = super::super::small_lift_corner(frames);
        let observations = Arc::new(Observations::new(&data));
        let trial = Trial::new(data.scene.fabric, Pose::default(), frames);
        let pool = WorkerPool::new(threads).unwrap();
        let record = Arc::new(Record::default());
        let steps = {
            let record = Arc::clone(&record);
            PooledSteps::new(pool.clone(), move || Recording {
                record: Arc::clone(&record),
                wait,
            })
        };
        let asked = Asked(steps, Arc::clone(&record));
        let fit = futures::executor::block_on(pool.run(move || {
            let (config, cancel) = (InnerConfig::default(), AtomicBool::new(false));
            let fit = fit_frames_with(&asked, &data.scene, &observations, &trial, &config, &cancel);
            futures::executor::block_on(fit)
        }));
        assert_eq!(fit.map(|f| f.failure), Ok(None));
        record
    }

    /// Every step of a wave (two, by default) is asked, and queued, before the first runs, so
    /// that a free thread can take one.
    #[test]
    fn a_waves_steps_are_queued_before_any_runs() {
        let record = fit_on_pool(1, false);
        let counts = record.counts.lock().unwrap();
        assert_eq!(counts.most_queued, 2);
        assert_eq!(counts.asked, counts.started);
    }

    /// A fit run on one of a pool's two threads runs its waves' steps on both at once.
    #[test]
    fn a_lone_fits_steps_share_the_pools_threads() {
        let record = fit_on_pool(2, true);
        assert!(
            record.counts.lock().unwrap().overlapped,
            "two steps ran at once"
        );
    }

    /// Steps run here on a 3-frame scene, and the resting cloth they start from.
    fn three_frame_steps() -> (LocalSteps, Arc<StartState>) {
        let data = super::super::small_lift_corner(3);
        let observations = Arc::new(Observations::new(&data));
        let pose = Pose::default();
        let steps = LocalSteps::new(&data.scene, &data.scene.fabric, &pose, &observations);
        let start = ClothState::at_rest(data.scene.grid.flat_positions(&pose));
        (steps, StartState::new(start))
    }

    /// A step run here returns the state it reaches whether or not it asks for it, with or
    /// without a look-ahead after it.
    #[test]
    fn a_step_run_here_returns_its_state_asked_or_not() {
        let (steps, start) = three_frame_steps();
        let step = |keep_state, lookahead| FrameStep {
            frame: 1,
            start: Arc::clone(&start),
            targets: vec![Vec3::new(0.0, 0.05, 0.0)],
            lookahead,
            lookahead_bound: None,
            keep_state,
        };
        let run = |s| futures::executor::block_on(steps.step(s)).expect("a step");
        let kept = run(step(true, None));
        assert!(kept.reached.is_some());
        for lookahead in [None, Some(vec![Vec3::new(0.0, 0.1, 0.0)])] {
            let value = run(step(false, lookahead));
            assert_eq!((value.error, &value.reached), (kept.error, &kept.reached));
        }
    }

    /// A step, or its look-ahead, past the scene's last frame is an error that names the
    /// frame, not a panic.
    #[test]
    fn a_step_past_the_last_frame_is_an_error() {
        let (steps, start) = three_frame_steps();
        let up = Vec3::new(0.0, 0.05, 0.0);
        for (frame, lookahead) in [(3, None), (2, Some(vec![up * 2.0]))] {
            let step = FrameStep {
                frame,
                start: Arc::clone(&start),
                targets: vec![up],
                lookahead,
                lookahead_bound: None,
                keep_state: false,
            };
            let err = futures::executor::block_on(steps.step(step)).expect_err("past the end");
            assert!(err.contains("at frame 3"), "{err}");
        }
    }
}
