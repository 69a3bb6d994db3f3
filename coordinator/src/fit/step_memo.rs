//! Frame steps already run, answered again without simulating them.
//!
//! A step's value is a function of what it simulates: the trial's evaluator (its fabric and
//! pose, whether the cloth is coarsened, whether tracks pull and the print scores), the
//! frame, the start state, the driven points' targets and the look-ahead's. The fits over
//! every frame of one fabric, one per look-ahead and smoothness weight, start from one state
//! and one guide and ask the same steps until their searches choose differently, and the
//! pilot repeats the first frames of the pose trial that chose its pose. A memo shared by
//! the trials of one scene answers a step an earlier trial ran with the values it found, to
//! the bit, so that every fit is the same with or without it; only the simulations run fall.

use std::collections::HashMap;
use std::future::Future;
use std::sync::Mutex;

use clothfit_cloth::dynamics::ClothState;
use clothfit_cloth::math::Vec3;
use futures::future::Either;
use sha2::{Digest, Sha256};

use super::frame_step::{skips_lookahead, FrameStep, FrameStepper, StartState, StepValue};
use super::trial::Trial;

/// A SHA-256 digest, by which the memo keys what it holds: two different steps never meet
/// under one key.
type Key = [u8; 32];

/// Entries held before the memo starts afresh, which bounds its memory (about 100 bytes an
/// entry) in a long-lived coordinator; the full fit of the lift-corner scene asks about 10⁵
/// steps in all.
const CAPACITY: usize = 1 << 20;

/// The values of the frame steps of one scene's trials, by what the steps simulate.
#[derive(Debug, Default)]
pub struct StepMemo {
    entries: Mutex<Entries>,
}

#[derive(Debug, Default)]
struct Entries {
    /// The error at a step's own frame, by [`step_key`].
    own: HashMap<Key, f64>,
    /// The error at its look-ahead's frame, by [`lookahead_key`].
    next: HashMap<Key, f64>,
}

impl StepMemo {
    /// `step`'s value when every part of it that `step` asks for is known. A step that
    /// keeps its state is always run: the memo holds values, not states.
    fn answer(&self, own: &Key, next: Option<&Key>, step: &FrameStep) -> Option<StepValue> {
        if step.keep_state {
            return None;
        }
        let entries = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        let error = *entries.own.get(own)?;
        // As `run_step` decides, so that the answer is the one a run would give.
        let lookahead_error = match next.filter(|_| !skips_lookahead(error, step.lookahead_bound)) {
            Some(key) => Some(*entries.next.get(key)?),
            None => None,
        };
        Some(StepValue {
            error,
            lookahead_error,
            reached: None,
            simulated: 0,
        })
    }

    fn record(&self, own: Key, next: Option<Key>, value: &StepValue) {
        let mut entries = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        if entries.own.len() + entries.next.len() >= CAPACITY {
            entries.own.clear();
            entries.next.clear();
        }
        entries.own.insert(own, value.error);
        if let (Some(key), Some(error)) = (next, value.lookahead_error) {
            entries.next.insert(key, error);
        }
    }
}

/// A trial's steps, answered from a memo where it knows them and run by `steps` where not.
pub struct Memoised<'a, S> {
    memo: &'a StepMemo,
    /// What the trial's evaluator is made from.
    trial: Key,
    steps: &'a S,
}

impl<'a, S> Memoised<'a, S> {
    /// `steps`, made for `trial` (its evaluator), answered from `memo`, which must hold only
    /// steps of the scene `steps` simulates.
    pub fn new(memo: &'a StepMemo, trial: &Trial, steps: &'a S) -> Memoised<'a, S> {
        // Debug formatting writes every field, floats exactly (shortest round trip), so a
        // field added to the fabric later cannot be left out of the key.
        let made_of = format!(
            "{:?}",
            (
                &trial.fabric,
                &trial.pose,
                trial.coarse,
                trial.untracked,
                trial.unprinted
            )
        );
        Memoised {
            memo,
            trial: Sha256::digest(made_of.as_bytes()).into(),
            steps,
        }
    }
}

impl<S: FrameStepper> FrameStepper for Memoised<'_, S> {
    fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
        let own = step_key(&self.trial, &step);
        let next = step.lookahead.as_deref().map(|at| lookahead_key(&own, at));
        // The step is asked of `steps` now, not when awaited, so that steps that queue work
        // (`PooledSteps`) queue a wave's steps together.
        let run = match self.memo.answer(&own, next.as_ref(), &step) {
            Some(value) => Either::Left(value),
            None => Either::Right(self.steps.step(step)),
        };
        async move {
            match run {
                Either::Left(value) => Ok(value),
                Either::Right(run) => {
                    // A failed step is not kept: it is rare, and its reason may be the
                    // look-ahead's.
                    let value = run.await?;
                    self.memo.record(own, next, &value);
                    Ok(value)
                }
            }
        }
    }
}

/// The key of a step's own frame: the trial's evaluator, the frame, the start state and
/// the targets.
fn step_key(trial: &Key, step: &FrameStep) -> Key {
    let mut hash = Sha256::new();
    hash.update(trial);
    hash.update(step.frame.to_le_bytes());
    hash.update(start_digest(&step.start));
    add_points(&mut hash, &step.targets);
    hash.finalize().into()
}

/// The key of a step's look-ahead: its own frame's key and the look-ahead's targets.
fn lookahead_key(own: &Key, at: &[Vec3]) -> Key {
    let mut hash = Sha256::new();
    hash.update(own);
    add_points(&mut hash, at);
    hash.finalize().into()
}

/// Every number of the state, once per state: the frame searches' trials share it.
fn start_digest(start: &StartState) -> &Key {
    start.digest.get_or_init(|| {
        // Named field by field, so that a field added to the state must be added here.
        let ClothState {
            time,
            positions,
            velocities,
            acceleration,
        } = &start.state;
        let mut hash = Sha256::new();
        hash.update(time.to_bits().to_le_bytes());
        for points in [positions, velocities, acceleration] {
            add_points(&mut hash, points);
        }
        hash.finalize().into()
    })
}

fn add_points(hash: &mut Sha256, points: &[Vec3]) {
    hash.update((points.len() as u64).to_le_bytes());
    for p in points {
        for c in p.iter() {
            hash.update(c.to_bits().to_le_bytes());
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
    use std::sync::Arc;

    use clothfit_cloth::model::{Fabric, Pose};
    use clothfit_cloth::pipeline::Observations;

    use super::super::{fit_frames, InnerConfig, InnerFit};
    use super::*;

    /// Scores a step by its targets' first coordinate, counting the steps it runs.
    #[derive(Default)]
    struct Counted(AtomicU32);

    impl FrameStepper for Counted {
        fn step(&self, step: FrameStep) -> impl Future<Output = Result<StepValue, String>> + Send {
            self.0.fetch_add(1, Ordering::Relaxed);
            let lookahead_error = step
                .lookahead
                .filter(|_| !skips_lookahead(step.targets[0].x, step.lookahead_bound))
                .map(|at| at[0].x);
            std::future::ready(Ok(StepValue::ran(
                step.targets[0].x,
                lookahead_error,
                step.keep_state.then(|| step.start.state.clone()),
            )))
        }
    }

    fn step(start: &Arc<StartState>, x: f64, lookahead: Option<f64>) -> FrameStep {
        FrameStep {
            frame: 1,
            start: Arc::clone(start),
            targets: vec![Vec3::new(x, 0.0, 0.0)],
            lookahead: lookahead.map(|l| vec![Vec3::new(l, 0.0, 0.0)]),
            lookahead_bound: None,
            keep_state: false,
        }
    }

    fn run(steps: &impl FrameStepper, step: FrameStep) -> StepValue {
        futures::executor::block_on(steps.step(step)).unwrap()
    }

    #[test]
    fn a_step_asked_again_is_answered_as_it_was_run() {
        let (memo, inner) = (StepMemo::default(), Counted::default());
        let trial = Trial::new(Default::default(), Pose::default(), 2);
        let steps = Memoised::new(&memo, &trial, &inner);
        let start = StartState::new(ClothState::at_rest(vec![Vec3::zeros(); 4]));
        let first = run(&steps, step(&start, 0.3, Some(0.5)));
        let again = run(&steps, step(&start, 0.3, Some(0.5)));
        assert_eq!((again.error, again.lookahead_error), (0.3, Some(0.5)));
        assert_eq!((first.simulated, again.simulated), (2, 0));
        // Below the bound its look-ahead is skipped, as a run skips it.
        let bounded = FrameStep {
            lookahead_bound: Some(0.2),
            ..step(&start, 0.3, Some(0.5))
        };
        assert_eq!(run(&steps, bounded).lookahead_error, None);
        // Its own frame alone is known too.
        assert_eq!(run(&steps, step(&start, 0.3, None)).simulated, 0);
        assert_eq!(inner.0.load(Ordering::Relaxed), 1);

        // Another look-ahead, other targets, another start, a step that keeps its state and
        // another trial's evaluator are all run.
        run(&steps, step(&start, 0.3, Some(0.6)));
        run(&steps, step(&start, 0.4, Some(0.5)));
        let moved = StartState::new(ClothState::at_rest(vec![Vec3::repeat(1e-9); 4]));
        run(&steps, step(&moved, 0.3, Some(0.5)));
        let kept = run(
            &steps,
            FrameStep {
                keep_state: true,
                ..step(&start, 0.3, None)
            },
        );
        assert!(kept.reached.is_some());
        let stiffer = Trial {
            fabric: Fabric {
                stretch: 2.0 * trial.fabric.stretch,
                ..trial.fabric
            },
            ..trial.clone()
        };
        run(
            &Memoised::new(&memo, &stiffer, &inner),
            step(&start, 0.3, Some(0.5)),
        );
        assert_eq!(inner.0.load(Ordering::Relaxed), 6);
    }

    #[test]
    fn a_step_skipped_under_a_bound_is_run_again_for_its_look_ahead() {
        let (memo, inner) = (StepMemo::default(), Counted::default());
        let trial = Trial::new(Default::default(), Pose::default(), 2);
        let steps = Memoised::new(&memo, &trial, &inner);
        let start = StartState::new(ClothState::at_rest(vec![Vec3::zeros(); 4]));
        let bounded = FrameStep {
            lookahead_bound: Some(0.2),
            ..step(&start, 0.3, Some(0.5))
        };
        assert_eq!(run(&steps, bounded).lookahead_error, None);
        let unbounded = run(&steps, step(&start, 0.3, Some(0.5)));
        assert_eq!(unbounded.lookahead_error, Some(0.5));
        assert_eq!(inner.0.load(Ordering::Relaxed), 2);
    }

    /// The fits over every frame of one fabric with two look-ahead weights, one after the
    /// other through one memo: each is the fit it is alone, to the bit, and the second runs
    /// fewer simulations where it repeats the first's steps.
    #[test]
    fn fits_through_a_memo_are_the_fits_alone_with_fewer_simulations() {
        let frames = 8;
        let data = super::super::small_lift_corner(frames);
        let observations = Arc::new(Observations::new(&data));
        let config = InnerConfig::default();
        let cancel = AtomicBool::new(false);
        let trial = |w| Trial {
            lookahead: Some(w),
            ..Trial::new(data.scene.fabric, Pose::default(), frames)
        };
        let fit = |w, memo| {
            fit_frames(
                &data.scene,
                &observations,
                &trial(w),
                &config,
                memo,
                &cancel,
            )
        };
        let memo = StepMemo::default();
        let (alone, again) = (fit(1.0, None), fit(1.0, None));
        assert_eq!(alone, again, "a fit is deterministic");
        let first = fit(1.0, Some(&memo));
        assert_eq!(first, alone, "a fit through an empty memo is the fit");
        let second = fit(2.0, Some(&memo));
        let second_alone = fit(2.0, None);
        assert_eq!(
            InnerFit {
                evaluations: 0,
                ..second.clone()
            },
            InnerFit {
                evaluations: 0,
                ..second_alone.clone()
            }
        );
        assert!(
            second.evaluations < second_alone.evaluations,
            "{} simulations through the memo, {} alone",
            second.evaluations,
            second_alone.evaluations
        );
        let repeat = fit(1.0, Some(&memo));
        assert_eq!(
            repeat.evaluations,
            frames as u64 - 1,
            "only the states rerun"
        );
        // Off with `memo`.
        let uncached = InnerConfig {
            memo: false,
            ..config.clone()
        };
        let off = fit_frames(
            &data.scene,
            &observations,
            &trial(1.0),
            &uncached,
            Some(&memo),
            &cancel,
        );
        let off_alone = fit_frames(
            &data.scene,
            &observations,
            &trial(1.0),
            &uncached,
            None,
            &cancel,
        );
        assert_eq!(off, off_alone);
    }
}
