use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::{FrameScorer, Observations};
use clothfit_cloth::scene::{InitialPose, Scene, SceneData};

use crate::apps::{
    Apps, AppsConfig, AppsError, AppsResult, EvalOutcome, Evaluator, HistoryEntry, Incumbent,
    Problem, Progress, Variable,
};

use super::fit_config::followed_frames;
use super::inner_fit::{ranking_error, replay_errors, replay_with, InnerFit};
use super::pose_estimate::{estimate_pose, symmetric_poses, PoseEstimate, PoseSearchConfig};
use super::trial::{Chains, Guide, LocalTrials, Trial, TrialOutcome, TrialRunner};
use super::FitConfig;
use tracing::{info, warn};

/// Fewest frames the inner fit runs to choose between poses that frame 0 cannot tell apart.
const POSE_TRIAL_FRAMES: u32 = 10;

/// How far the observed silhouettes must have moved from the resting cloth's (fit error of
/// the flat cloth) before the pose trials stop: about 5 % of each of two fit cameras'
/// silhouettes. A pose whose driven points are elsewhere cannot follow that motion, so the
/// trials' errors differ by about as much.
const POSE_MOTION_ERROR: f64 = 0.1;

/// How many of a fabric's fits over every frame run at once. Each later pair is bounded by
/// the fits before it; two keep two cores busy (each fit's frame searches send waves of two
/// trials) while leaving most fits a bound. A constant, not the worker count, so that which
/// fits stop early is the same with any number of workers.
const FITS_AT_ONCE: usize = 2;

/// Why a fit failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FitError {
    #[error("the outer search failed: {0}")]
    Outer(#[from] AppsError),
    #[error("no fabric candidate could be simulated through the scene: {reason}")]
    NoCompleteFit { reason: String },
}

/// The result of a two-layer fit.
#[derive(Clone, Debug)]
pub struct FitOutcome {
    pub fabric: Fabric,
    pub pose: Pose,
    /// The pose search, when the scene asked for one.
    pub pose_estimate: Option<PoseEstimate>,
    /// The inner fit of the best fabric: driven motion, cloth positions, per-frame errors.
    pub best: InnerFit,
    /// Outer evaluations (whole inner fits, abandoned ones included).
    pub outer_evaluations: u64,
    /// Outer evaluations stopped early by the incumbent's bound.
    pub abandoned: u64,
    /// One-frame simulations over the whole fit.
    pub inner_evaluations: u64,
    /// Best outer error against evaluations and time.
    pub history: Vec<HistoryEntry>,
    pub wall: Duration,
    /// True when the fit was cancelled and this is the best found until then.
    pub cancelled: bool,
}

/// Fits the scene's free fabric parameters (outer pattern search) and, for each candidate, the
/// driven points frame by frame (inner fit, a [`Trial`] run by `runner`). The outer error is
/// the sum of the frame errors of the fit cameras; each outer evaluation stops once its
/// partial sum exceeds the incumbent's. `progress` sees every outer evaluation; setting
/// `cancel` stops the fit early with the best result so far.
pub fn fit(
    data: &SceneData,
    config: &FitConfig,
    runner: &impl TrialRunner,
    progress: impl FnMut(&Progress) + Send + 'static,
    cancel: Arc<AtomicBool>,
) -> Result<FitOutcome, FitError> {
    futures::executor::block_on(fit_async(data, config, runner, progress, cancel))
}

/// [`fit`] with its trials on `config.threads` local threads.
pub fn fit_local(
    data: &SceneData,
    config: &FitConfig,
    progress: impl FnMut(&Progress) + Send + 'static,
    cancel: Arc<AtomicBool>,
) -> Result<FitOutcome, FitError> {
    let runner = LocalTrials::new(
        config.threads.max(1),
        Arc::new(data.scene.clone()),
        Arc::new(Observations::new(data)),
        config.inner.clone(),
        Arc::clone(&cancel),
    )?;
    fit(data, config, &runner, progress, cancel)
}

async fn fit_async(
    data: &SceneData,
    config: &FitConfig,
    runner: &impl TrialRunner,
    progress: impl FnMut(&Progress) + Send + 'static,
    cancel: Arc<AtomicBool>,
) -> Result<FitOutcome, FitError> {
    let started = Instant::now();
    let scene = &data.scene;
    let observations = Arc::new(Observations::new(data));
    let frames = config.frames.unwrap_or(scene.frames).clamp(1, scene.frames);
    let mut inner_evaluations = 0;
    // The search's trials simulate a coarser cloth where the scene's is finer (see
    // `FitConfig::search_resolution`) and without the scene's tracks when asked (see
    // `FitConfig::untracked_search`), and its ranking trials score without its print unless
    // asked (see `FitConfig::print_search`); the fits that give the result simulate and score
    // the scene as it is, in fits of their own where the search's differ.
    let coarse = config
        .search_resolution
        .filter(|&side| scene.coarsened(side as usize).is_some());
    if let Some(side) = coarse {
        info!(
            particles_per_side = side,
            "the outer search simulates a coarser cloth"
        );
    }
    let untracked = config.untracked_search && observations.attraction().is_some();
    if untracked {
        info!("the outer search runs without the tracks");
    }
    let unprinted = !config.print_search && observations.has_print();
    if unprinted {
        info!("the outer search scores the silhouettes without the print");
    }
    let refit_whole = coarse.is_some() || untracked;
    let (tolerance, smoothness) = (config.search_tolerance, config.search_smoothness);
    let search = SearchTrials {
        coarse,
        tolerance,
        smoothness,
        untracked,
        unprinted,
    };
    let (searched, ranking) = (|t| search.searched(t), |t| search.ranking(t));
    let follow = Follow {
        scene,
        observations: &observations,
        lost_error: config.lost_error(),
    };

    let (pose, pose_estimate) = match scene.initial {
        InitialPose::Known(pose) => (pose, None),
        InitialPose::Estimate => {
            let estimate = estimate_pose(scene, &observations, &PoseSearchConfig::default()).await;
            // Frame 0 cannot tell symmetric poses apart; the first frames of motion can.
            let candidates = symmetric_poses(scene, &estimate.pose);
            let trial_frames = pose_trial_frames(scene, &observations, &estimate.pose, frames);
            info!(
                poses = candidates.len(),
                frames = trial_frames,
                "choosing the first pose"
            );
            let trials = candidates
                .iter()
                .map(|p| runner.run(ranking(Trial::new(scene.fabric, *p, trial_frames))));
            let outcomes = futures::future::join_all(trials).await;
            inner_evaluations += outcomes.iter().map(|o| o.evaluations).sum::<u64>();
            let best = candidates
                .into_iter()
                .zip(&outcomes)
                .min_by(|a, b| a.1.total_error.total_cmp(&b.1.total_error))
                .map_or(estimate.pose, |(p, _)| p);
            (best, Some(estimate))
        }
    };

    let free = scene.free.clone();
    let variables: Vec<Variable> = free
        .iter()
        .map(|f| {
            let v = if f.log {
                Variable::log10(f.min, f.max)
            } else {
                Variable::linear(f.min, f.max)
            };
            v.with_start(scene.fabric.get(f.param).clamp(f.min, f.max))
        })
        .collect();
    let fabric_at = |x: &[f64]| fabric_at(scene, x);

    if variables.is_empty() {
        let trial = Trial::new(scene.fabric, pose, frames);
        let (outcome, evaluations) = best_lookahead(runner, trial, config, None).await;
        inner_evaluations += evaluations;
        if let Some(reason) = outcome.failure.clone() {
            return Err(FitError::NoCompleteFit { reason });
        }
        let best = complete(scene, &observations, &scene.fabric, &pose, outcome, false)?;
        return Ok(FitOutcome {
            fabric: scene.fabric,
            pose,
            pose_estimate,
            outer_evaluations: 1,
            abandoned: 0,
            inner_evaluations,
            history: Vec::new(),
            wall: started.elapsed(),
            cancelled: cancel.load(Ordering::Relaxed),
            best,
        });
    }

    // Continuation over frames: the first stage searches a prefix of the scene; each later
    // stage extends it to the frames the last stage's best fabric still follows, starting
    // there with shorter steps. A fabric fitted to frames the inner fit has lost is fitted
    // to noise, so frames are added only as the fit can follow them.
    let progress = Arc::new(Mutex::new(progress));
    let mut x: Vec<f64> = variables.iter().filter_map(|v| v.start).collect();
    let mut stage_frames = config
        .continuation
        .as_ref()
        .map_or(frames, |c| c.first_frames.clamp(1, frames));
    let mut best: Option<(Fabric, TrialOutcome)> = None;
    // Whether `best` is a ranking trial's, a fabric candidate's, rather than a fit over
    // every frame.
    let mut best_ranked = false;
    // The driven motion every candidate of the next stage starts from (see `FitConfig::guide`).
    let mut guide: Option<Arc<Guide>> = None;
    let mut failure = None;
    let (mut outer_evaluations, mut abandoned) = (0, 0);
    let mut history = Vec::new();
    for k in 0.. {
        // The stages share the evaluation budget.
        let budget = config
            .outer
            .max_evaluations
            .map(|m| m.saturating_sub(outer_evaluations));
        if budget == Some(0) {
            break;
        }
        let outer = AppsConfig {
            initial_step: config.outer.initial_step * 0.5f64.powi(k),
            max_evaluations: budget,
            ..config.outer.clone()
        };
        let stage_variables = variables
            .iter()
            .zip(&x)
            .map(|(v, &s)| v.with_start(s))
            .collect();
        if config.guide && guide.is_none() {
            info!(
                stage = k,
                frames = stage_frames,
                "the pilot fit of the start fabric"
            );
            // The pilot: the start's own motion, which every candidate of the stage then
            // starts from, so that they are compared from the same start.
            let pilot = ranking(Trial::new(fabric_at(&x), pose, stage_frames));
            let outcome = runner.run(pilot.clone()).await;
            inner_evaluations += outcome.evaluations;
            if outcome.failure.is_none() {
                guide = Some(follow.motion(&pilot, &outcome));
            }
        }
        let offset = Offset {
            evaluations: outer_evaluations,
            elapsed: started.elapsed(),
        };
        let stage_guide = guide.take();
        let stage = OuterStage {
            runner,
            fabric_at: &fabric_at,
            pose,
            frames: stage_frames,
            early_abandon: config.early_abandon,
            guide: stage_guide.clone(),
            search,
            cancel: Arc::clone(&cancel),
        };
        info!(stage = k, frames = stage_frames, "outer search");
        let (result, tally) = stage
            .search(stage_variables, outer, offset, Arc::clone(&progress))
            .await?;
        inner_evaluations += tally.inner_evaluations;
        abandoned += tally.abandoned;
        match result {
            Ok(r) => {
                outer_evaluations += r.evaluations;
                history.extend(r.history.iter().map(|h| offset.apply(h)));
                failure = r.failures.first().map(|f| f.reason.clone());
                if tally.best.is_some() {
                    x = r.best_x;
                }
            }
            Err(e) => failure = Some(e.to_string()),
        }
        let Some((fabric, outcome)) = tally.best else {
            break;
        };
        if cancel.load(Ordering::Relaxed) || (stage_frames == frames && (refit_whole || unprinted))
        {
            best = Some((fabric, outcome));
            best_ranked = true;
            break;
        }
        if stage_frames == frames {
            // The search's best is the fit with the search's own look-ahead, unless the
            // search ran at another tolerance or smoothness; the others start from the same
            // guide.
            let trial = Trial {
                guide: stage_guide,
                ..Trial::new(fabric, pose, frames)
            };
            let known = (tolerance.is_none_or(|t| t == config.inner.tolerance)
                && smoothness.is_none_or(|w| w == config.inner.smoothness))
            .then_some((config.inner.lookahead, outcome));
            let (outcome, evaluations) = best_lookahead(runner, trial, config, known).await;
            inner_evaluations += evaluations;
            best = lowest_whole(best, (fabric, outcome));
            break;
        }
        info!(
            stage = k,
            frames, "the stage's best fabric over every frame"
        );
        let whole = searched(Trial::new(fabric, pose, frames));
        let candidate = ranking(Trial::new(fabric, pose, stage_frames));
        let from = follow.motion(&candidate, &outcome);
        let (outcome, evaluations) = fit_every_frame(runner, whole.clone(), config, from).await?;
        inner_evaluations += evaluations;
        let errors = follow.errors(&whole, &outcome);
        let next = config
            .continuation
            .as_ref()
            .and_then(|c| c.next_stage(stage_frames, &errors));
        if next.is_some() {
            // The next stage's frames are those `whole` followed.
            guide = config.guide.then(|| follow.motion_with(&errors, &outcome));
        }
        let whole = outcome;
        best = lowest_whole(best, (fabric, whole));
        match next {
            Some(n) => stage_frames = n,
            None => break,
        }
    }
    let Some((fabric, mut outcome)) = best else {
        let reason = failure.unwrap_or_else(|| "no evaluation completed".into());
        return Err(FitError::NoCompleteFit { reason });
    };
    // Until the refit replaces it, the outcome is a search trial's, simulated as the search
    // simulates.
    let mut untracked_outcome = untracked;
    if (refit_whole || best_ranked) && !cancel.load(Ordering::Relaxed) {
        info!(
            frames,
            "the best fabric over every frame, simulated as the scene is"
        );
        let found = if best_ranked {
            ranking(Trial::new(fabric, pose, frames))
        } else {
            searched(Trial::new(fabric, pose, frames))
        };
        let from = follow.motion(&found, &outcome);
        let fine = Trial::new(fabric, pose, frames);
        let (fine, evaluations) = fit_every_frame(runner, fine, config, from).await?;
        inner_evaluations += evaluations;
        outcome = fine;
        untracked_outcome = false;
    }
    let best = complete(
        scene,
        &observations,
        &fabric,
        &pose,
        outcome,
        untracked_outcome,
    )?;
    Ok(FitOutcome {
        fabric,
        pose,
        pose_estimate,
        best,
        outer_evaluations,
        abandoned,
        inner_evaluations,
        history,
        wall: started.elapsed(),
        cancelled: cancel.load(Ordering::Relaxed),
    })
}

/// The fit over every frame of `later`, unless `kept`, an earlier stage's, scores lower: both
/// fit the same frames on the same cameras, and a later stage's fabric, fitted to more frames,
/// may still lose the cloth where an earlier one's fit followed it.
fn lowest_whole(
    kept: Option<(Fabric, TrialOutcome)>,
    later: (Fabric, TrialOutcome),
) -> Option<(Fabric, TrialOutcome)> {
    match kept {
        Some(kept) if ranked(&kept.1, &later.1).is_lt() => {
            info!(
                kept = kept.1.total_error,
                later = later.1.total_error,
                "an earlier stage's fit over every frame scores lower and is kept"
            );
            Some(kept)
        }
        _ => Some(later),
    }
}

/// [`best_lookahead`] of `trial` (over every frame) started from the motion `from` (another
/// fit's, as far as it followed the cloth), when guides are on; a fit that failed with every
/// weight is no fit.
async fn fit_every_frame(
    runner: &impl TrialRunner,
    trial: Trial,
    config: &FitConfig,
    from: Arc<Guide>,
) -> Result<(TrialOutcome, u64), FitError> {
    let trial = Trial {
        guide: config.guide.then_some(from),
        ..trial
    };
    let (outcome, evaluations) = best_lookahead(runner, trial, config, None).await;
    match outcome.failure.clone() {
        Some(reason) => Err(FitError::NoCompleteFit { reason }),
        None => Ok((outcome, evaluations)),
    }
}

/// The inner fit of `trial` with each of `config.lookaheads` as its look-ahead weight and each
/// of `config.final_smoothness()` as its smoothness, keeping the one with the lowest total
/// error (the first of equals), and the simulations run. They run [`FITS_AT_ONCE`] at a
/// time, every weight of one smoothness before the next smoothness: a fit whose running error
/// passes the lowest total of those before it cannot be kept, so it stops there. `known` is
/// the fit with one of the look-ahead weights and the frame searches' own smoothness, already
/// run. Which frames a frame-by-frame fit of a swing loses is chaotic in both weights, and a
/// fit that lost the cloth scores far worse on the fit cameras than one that followed it.
async fn best_lookahead(
    runner: &impl TrialRunner,
    trial: Trial,
    config: &FitConfig,
    known: Option<(f64, TrialOutcome)>,
) -> (TrialOutcome, u64) {
    // The frame searches' own smoothness travels as unset, so that their trials stay as
    // they were before smoothness weights of their own.
    let own = config.inner.smoothness;
    let smoothness = |s: f64| (s != own).then_some(s);
    let known_weight = known.as_ref().map(|(w, _)| *w);
    // Each fit with its weights; a look-ahead of `None` for chains, whose inner fit logs the
    // weight it kept.
    let mut fits: Vec<_> = known
        .map(|(w, o)| ((Some(w), own), o))
        .into_iter()
        .collect();
    let mut evaluations = 0;
    let mut queued = Vec::new();
    for s in config.final_smoothness() {
        let weights: Vec<f64> = (config.final_lookaheads().into_iter())
            .filter(|&w| known_weight.is_none_or(|k| (k, own) != (w, s)))
            .collect();
        let trial = Trial {
            smoothness: smoothness(s),
            ..trial.clone()
        };
        if config.rescue && !weights.is_empty() {
            let trial = Trial {
                chains: Some(Chains {
                    lookaheads: weights,
                    lost_error: config.lost_error(),
                }),
                ..trial
            };
            queued.push(((None, s), trial));
        } else {
            queued.extend(weights.into_iter().map(|w| {
                let trial = Trial {
                    lookahead: Some(w),
                    ..trial.clone()
                };
                ((Some(w), s), trial)
            }));
        }
    }
    // A few at a time, each bounded by the lowest total of those run before it: the more
    // fits have run, the sooner one that lost the cloth passes that bound and stops. With
    // rescue each smoothness is one trial of chains, and they run one after the other.
    let at_once = if config.rescue { 1 } else { FITS_AT_ONCE };
    for batch in queued.chunks(at_once) {
        let bound = lowest_complete(fits.iter().map(|(_, o)| o));
        let runs = batch.iter().map(|(weights, trial)| {
            let trial = Trial {
                abandon_above: bound,
                ..trial.clone()
            };
            async move { (*weights, runner.run(trial).await) }
        });
        let ran = futures::future::join_all(runs).await;
        evaluations += ran.iter().map(|(_, o)| o.evaluations).sum::<u64>();
        fits.extend(ran);
    }
    for ((w, s), o) in &fits {
        info!(
            lookahead = ?w,
            smoothness = s,
            total_error = o.total_error,
            "inner fit over every frame"
        );
    }
    let ((weight, smoothness), best) = fits
        .into_iter()
        .min_by(|a, b| ranked(&a.1, &b.1))
        .expect("at least one look-ahead weight");
    info!(
        lookahead = ?weight,
        smoothness,
        "kept the inner fit with the lowest error"
    );
    (best, evaluations)
}

/// The lowest total error of the fits that ran to the end.
fn lowest_complete<'a>(fits: impl Iterator<Item = &'a TrialOutcome>) -> Option<f64> {
    fits.filter(|o| o.failure.is_none() && o.abandoned_at.is_none())
        .map(|o| o.total_error)
        .min_by(f64::total_cmp)
}

/// Orders fits of the same frames, best first: by total error, a fit cut short (cancelled)
/// after every complete one and a failed one last.
fn ranked(a: &TrialOutcome, b: &TrialOutcome) -> std::cmp::Ordering {
    let error = |o: &TrialOutcome| ranking_error(&o.failure, o.total_error);
    (a.abandoned_at.is_some().cmp(&b.abandoned_at.is_some())).then(error(a).total_cmp(&error(b)))
}

/// How far a fit followed the cloth: up to the first frame whose error by the silhouettes (and
/// the tracks' score) is above `FitConfig::lost_error`. That threshold is one of silhouettes,
/// so a fit that scored the print too is judged by replaying its motion without it.
struct Follow<'a> {
    scene: &'a Scene,
    observations: &'a Arc<Observations>,
    lost_error: f64,
}

impl Follow<'_> {
    /// `outcome`'s frame errors, `trial`'s fit, without the print.
    fn errors(&self, trial: &Trial, outcome: &TrialOutcome) -> Vec<f64> {
        if trial.unprinted || !self.observations.has_print() || outcome.driven.len() < 2 {
            return outcome.frame_errors.clone();
        }
        let unprinted = Trial {
            unprinted: true,
            ..trial.clone()
        };
        let simulated = unprinted.simulated(self.scene);
        let evaluator = unprinted.evaluator(&simulated, self.observations);
        match replay_errors(evaluator, &simulated, &trial.pose, &outcome.driven) {
            Ok(later) => (outcome.frame_errors.iter().take(1).copied())
                .chain(later)
                .collect(),
            Err(reason) => {
                // The print only adds to a frame's error, so the fit followed no further.
                warn!(%reason, "a fit's motion did not replay; judged with its print");
                outcome.frame_errors.clone()
            }
        }
    }

    /// `outcome`'s driven motion, `trial`'s fit, up to the first frame it lost: a lost motion
    /// is no start.
    fn motion(&self, trial: &Trial, outcome: &TrialOutcome) -> Arc<Guide> {
        self.motion_with(&self.errors(trial, outcome), outcome)
    }

    /// [`Follow::motion`] of `outcome`, whose errors without the print are `errors`.
    fn motion_with(&self, errors: &[f64], outcome: &TrialOutcome) -> Arc<Guide> {
        let followed = followed_frames(errors, self.lost_error).min(outcome.driven.len());
        Arc::new(outcome.driven[..followed].to_vec())
    }
}

/// The scene's fabric with its free parameters set to `x` (in the order of `scene.free`).
pub fn fabric_at(scene: &Scene, x: &[f64]) -> Fabric {
    let mut fabric = scene.fabric;
    for (f, v) in scene.free.iter().zip(x) {
        fabric.set(f.param, *v);
    }
    fabric
}

/// The best trial's inner fit with its cloth positions, replayed from its driven motion.
fn complete(
    scene: &Scene,
    observations: &Arc<Observations>,
    fabric: &Fabric,
    pose: &Pose,
    outcome: TrialOutcome,
    untracked: bool,
) -> Result<InnerFit, FitError> {
    let replayed = Trial {
        untracked,
        ..Trial::new(*fabric, *pose, 0)
    };
    let positions = replay_with(
        replayed.evaluator(scene, observations),
        scene,
        pose,
        &outcome.driven,
    )
    .map_err(|reason| FitError::NoCompleteFit { reason })?;
    Ok(InnerFit {
        total_error: outcome.total_error,
        frame_errors: outcome.frame_errors,
        driven: outcome.driven,
        positions,
        evaluations: outcome.evaluations,
        abandoned_at: outcome.abandoned_at,
        failure: outcome.failure,
    })
}

/// What the outer evaluations of one stage have found, beside the search's own record.
#[derive(Default)]
struct Tally {
    best: Option<(Fabric, TrialOutcome)>,
    abandoned: u64,
    inner_evaluations: u64,
}

/// Where a stage's own counts start in the whole fit's.
#[derive(Clone, Copy)]
struct Offset {
    evaluations: u64,
    elapsed: Duration,
}

impl Offset {
    fn apply(&self, h: &HistoryEntry) -> HistoryEntry {
        HistoryEntry {
            evaluation: h.evaluation + self.evaluations,
            elapsed: h.elapsed + self.elapsed,
            best_value: h.best_value,
        }
    }
}

/// One stage of the outer search: the free fabric parameters fitted to the first `frames`.
struct OuterStage<'a, R, F> {
    runner: &'a R,
    fabric_at: &'a F,
    pose: Pose,
    frames: u32,
    early_abandon: bool,
    /// The driven motion every candidate's frame searches start from.
    guide: Option<Arc<Guide>>,
    search: SearchTrials,
    cancel: Arc<AtomicBool>,
}

/// How the outer search's trials differ from the fits that give the result.
#[derive(Clone, Copy, Debug)]
struct SearchTrials {
    /// `Trial::coarse` of every search trial (`FitConfig::search_resolution`).
    coarse: Option<u32>,
    /// `Trial::tolerance` of the trials that rank fabrics (`FitConfig::search_tolerance`).
    tolerance: Option<f64>,
    /// `Trial::smoothness` of the trials that rank fabrics (`FitConfig::search_smoothness`).
    smoothness: Option<f64>,
    /// `Trial::untracked` of every search trial (`FitConfig::untracked_search`).
    untracked: bool,
    /// `Trial::unprinted` of the trials that rank fabrics (not `FitConfig::print_search`).
    unprinted: bool,
}

impl SearchTrials {
    /// `trial` as one of the search's fits over every frame, which choose the next stage and,
    /// unless the search simulates another cloth, give the result: they score the print.
    fn searched(self, trial: Trial) -> Trial {
        Trial {
            coarse: self.coarse,
            untracked: self.untracked,
            ..trial
        }
    }

    /// `trial` as a pose trial, the pilot or a fabric candidate: the trials that rank.
    fn ranking(self, trial: Trial) -> Trial {
        Trial {
            tolerance: self.tolerance,
            smoothness: self.smoothness,
            unprinted: self.unprinted,
            ..self.searched(trial)
        }
    }
}

impl<R, F> OuterStage<'_, R, F>
where
    R: TrialRunner,
    F: Fn(&[f64]) -> Fabric + Sync,
{
    /// Runs the stage's search; `progress` sees its reports with the whole fit's counts.
    async fn search<P>(
        self,
        variables: Vec<Variable>,
        config: AppsConfig,
        offset: Offset,
        progress: Arc<Mutex<P>>,
    ) -> Result<(Result<AppsResult, AppsError>, Tally), FitError>
    where
        P: FnMut(&Progress) + Send + 'static,
    {
        // The incumbent's error bounds every evaluation, so that abandonment does not
        // depend on timing.
        let incumbent = Incumbent::new();
        let objective = OuterObjective {
            stage: self,
            incumbent: incumbent.clone(),
            tally: Mutex::new(Tally::default()),
        };
        let mut search =
            Apps::new(Problem::new(variables)?, config)?.with_progress(move |p: &Progress| {
                incumbent.record(p);
                let whole = Progress {
                    evaluations: p.evaluations + offset.evaluations,
                    elapsed: p.elapsed + offset.elapsed,
                    ..p.clone()
                };
                (progress.lock().unwrap_or_else(|e| e.into_inner()))(&whole);
            });
        let result = search.run(&objective).await;
        let tally = objective
            .tally
            .into_inner()
            .unwrap_or_else(|p| p.into_inner());
        Ok((result, tally))
    }
}

/// Frames the pose trials run, out of `frames`: through the first frame whose observed
/// silhouettes have moved `POSE_MOTION_ERROR` from the cloth resting in `pose` (which is the
/// same for every symmetric pose), and at least `POSE_TRIAL_FRAMES`. Until the cloth moves,
/// every pose fits alike and the choice between them would be noise.
fn pose_trial_frames(
    scene: &Scene,
    observations: &Arc<Observations>,
    pose: &Pose,
    frames: u32,
) -> u32 {
    let resting = scene.grid.flat_positions(pose);
    let mut scorer = FrameScorer::shared(Arc::clone(observations));
    let moved = (1..frames).find(|&f| {
        scorer
            .fit_error(f, &resting)
            .map_or(true, |e| e.is_nan() || e >= POSE_MOTION_ERROR)
    });
    moved
        .map_or(frames, |f| f + 1)
        .clamp(POSE_TRIAL_FRAMES.min(frames), frames)
}

/// The outer objective: a fabric's error is its trial's total error.
struct OuterObjective<'a, R, F> {
    stage: OuterStage<'a, R, F>,
    incumbent: Incumbent,
    tally: Mutex<Tally>,
}

impl<R, F> Evaluator for OuterObjective<'_, R, F>
where
    R: TrialRunner,
    F: Fn(&[f64]) -> Fabric + Sync,
{
    fn evaluate(&self, x: &[f64]) -> impl Future<Output = EvalOutcome> + Send {
        let stage = &self.stage;
        // Read now, when the search asks, not when the trial starts: the bound must not
        // depend on how soon a worker is free.
        let best = self.incumbent.value();
        let fabric = (stage.fabric_at)(x);
        let trial = stage.search.ranking(Trial {
            abandon_above: stage.early_abandon.then_some(best),
            guide: stage.guide.clone(),
            ..Trial::new(fabric, stage.pose, stage.frames)
        });
        async move {
            if stage.cancel.load(Ordering::Relaxed) {
                return EvalOutcome::failed("cancelled");
            }
            let outcome = stage.runner.run(trial).await;
            let mut tally = self.tally.lock().unwrap_or_else(|p| p.into_inner());
            tally.inner_evaluations += outcome.evaluations;
            if let Some(reason) = &outcome.failure {
                return EvalOutcome::failed(reason.clone());
            }
            let total = outcome.total_error;
            if outcome.abandoned_at.is_some() {
                tally.abandoned += 1;
                return EvalOutcome::Value(total);
            }
            if tally
                .best
                .as_ref()
                .is_none_or(|(_, b)| total < b.total_error)
            {
                tally.best = Some((fabric, outcome));
            }
            EvalOutcome::Value(total)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::{Continuation, InnerConfig};
    use clothfit_cloth::math::Vec3;
    use clothfit_cloth::model::FabricParam;
    use clothfit_cloth::raster::BitMask;
    use clothfit_cloth::scene::PrintSettings;
    use futures::FutureExt;

    const FRAMES: u32 = 60;
    /// Frames the stand-in fit follows; after them every fabric loses the cloth.
    const FOLLOWED: u32 = 30;

    /// A stand-in inner fit: its frames up to `FOLLOWED` score the distance of the fabric
    /// from stretch 800, bend 0.02 (in decades); the later ones are lost, and score best
    /// with the stiffest fabric, as a lost fit that happens to land near the cloth does.
    struct LostTail {
        rest: Vec<Vec3>,
    }

    impl TrialRunner for LostTail {
        fn run(&self, trial: Trial) -> impl Future<Output = TrialOutcome> + Send {
            let f = trial.fabric;
            let near = libm::log10(f.stretch / 800.0).powi(2) + libm::log10(f.bend / 0.02).powi(2);
            let frame_errors: Vec<f64> = (0..trial.frames)
                .map(|frame| {
                    if frame < FOLLOWED {
                        0.001 + 0.01 * near
                    } else {
                        0.1 + 0.05 * libm::log10(5000.0 / f.stretch)
                    }
                })
                .collect();
            std::future::ready(TrialOutcome {
                total_error: frame_errors.iter().sum(),
                driven: vec![self.rest.clone(); frame_errors.len()],
                frame_errors,
                evaluations: u64::from(trial.frames),
                abandoned_at: None,
                failure: None,
            })
        }
    }

    /// Records the trials it runs; each trial's driven motion tells its fabric apart.
    struct Recorded {
        runner: LostTail,
        trials: Mutex<Vec<(Trial, TrialOutcome)>>,
    }

    impl TrialRunner for Recorded {
        fn run(&self, trial: Trial) -> impl Future<Output = TrialOutcome> + Send {
            let mut outcome = (self.runner.run(trial.clone()))
                .now_or_never()
                .expect("the stand-in answers at once");
            let offset = Vec3::new(trial.fabric.stretch * 1e-6, 0.0, 0.0);
            for p in outcome.driven.iter_mut().flatten() {
                *p += offset;
            }
            let mut trials = self.trials.lock().unwrap();
            trials.push((trial, outcome.clone()));
            std::future::ready(outcome)
        }
    }

    fn fit_by(runner: &impl TrialRunner, config: FitConfig) -> FitOutcome {
        fit_of(&super::super::small_lift_corner(FRAMES), runner, config)
    }

    fn fit_of(data: &SceneData, runner: &impl TrialRunner, config: FitConfig) -> FitOutcome {
        let config = FitConfig {
            outer: AppsConfig {
                max_evaluations: Some(200),
                step_tolerance: 0.005,
                ..config.outer
            },
            ..config
        };
        let outcome = fit(
            data,
            &config,
            runner,
            |_: &Progress| {},
            Arc::new(AtomicBool::new(false)),
        )
        .unwrap();
        assert_eq!(outcome.best.frame_errors.len(), FRAMES as usize);
        outcome
    }

    /// The default fit with the fits over every frame at the frame searches' smoothness alone,
    /// for the tests of what the look-ahead weights and the search's settings do.
    fn one_smoothness() -> FitConfig {
        FitConfig {
            result_smoothness: Vec::new(),
            ..FitConfig::default()
        }
    }

    /// The fit by a [`Recorded`] stand-in, and the trials it ran.
    fn recorded_fit(config: FitConfig) -> (FitOutcome, Vec<(Trial, TrialOutcome)>) {
        recorded_fit_of(&super::super::small_lift_corner(FRAMES), config)
    }

    /// [`recorded_fit`] of `data`.
    fn recorded_fit_of(
        data: &SceneData,
        config: FitConfig,
    ) -> (FitOutcome, Vec<(Trial, TrialOutcome)>) {
        let runner = Recorded {
            runner: lost_tail(),
            trials: Mutex::new(Vec::new()),
        };
        let outcome = fit_of(data, &runner, config);
        (outcome, runner.trials.into_inner().unwrap())
    }

    /// The stand-in's driven points rest where the small scene's do.
    fn lost_tail() -> LostTail {
        let data = super::super::small_lift_corner(FRAMES);
        let flat = data.scene.grid.flat_positions(&Pose::default());
        let rest = data
            .scene
            .driven
            .iter()
            .map(|d| flat[data.scene.grid.index(d.particle.0, d.particle.1)])
            .collect();
        LostTail { rest }
    }

    fn fit_with(continuation: Option<Continuation>) -> FitOutcome {
        let config = FitConfig {
            continuation,
            ..FitConfig::default()
        };
        fit_by(&lost_tail(), config)
    }

    #[test]
    fn every_candidate_of_a_stage_starts_from_the_start_fabrics_motion() {
        for guide in [true, false] {
            let (outcome, trials) = recorded_fit(FitConfig {
                guide,
                continuation: None,
                ..one_smoothness()
            });
            assert!(trials.len() > 10, "{} trials", trials.len());
            // The first trial is the start fabric's, unguided: with guides, a pilot outside
            // the search, so one more trial than outer evaluations.
            let (first, pilot) = &trials[0];
            assert!(first.guide.is_none());
            let start = super::super::small_lift_corner(1).scene.fabric;
            assert!((first.fabric.stretch / start.stretch - 1.0).abs() < 1e-12);
            // Beside them, the best fabric's fits with the other look-ahead weights.
            let others = FitConfig::default().lookaheads.len() as u64 - 1;
            assert_eq!(
                trials.len() as u64,
                outcome.outer_evaluations + u64::from(guide) + others
            );
            for (k, (trial, _)) in trials.iter().enumerate().skip(1) {
                match &trial.guide {
                    // As far as the pilot followed the cloth.
                    Some(g) => assert!(
                        guide && **g == pilot.driven[..FOLLOWED as usize],
                        "trial {k}"
                    ),
                    None => assert!(!guide, "trial {k} has no guide"),
                }
            }
        }
    }

    /// `LostTail` with an error per frame that grows with the look-ahead weight's distance
    /// from 2; with weight 3 it fails, scoring nothing.
    struct Weighted {
        runner: LostTail,
        trials: Mutex<Vec<(Trial, TrialOutcome)>>,
    }

    impl TrialRunner for Weighted {
        fn run(&self, trial: Trial) -> impl Future<Output = TrialOutcome> + Send {
            let w = trial
                .lookahead
                .unwrap_or(FitConfig::default().inner.lookahead);
            let mut outcome = (self.runner.run(trial.clone()))
                .now_or_never()
                .expect("the stand-in answers at once");
            for e in &mut outcome.frame_errors {
                *e += 0.01 * (w - 2.0).abs();
            }
            outcome.total_error = outcome.frame_errors.iter().sum();
            if w == 3.0 {
                outcome = TrialOutcome {
                    total_error: 0.0,
                    ..TrialOutcome::failed("diverged")
                };
            }
            self.trials.lock().unwrap().push((trial, outcome.clone()));
            std::future::ready(outcome)
        }
    }

    #[test]
    fn the_fit_over_every_frame_keeps_the_look_ahead_with_the_lowest_error() {
        for continuation in [None, Some(Continuation::default())] {
            let one_stage = continuation.is_none();
            let runner = Weighted {
                runner: lost_tail(),
                trials: Mutex::new(Vec::new()),
            };
            let config = FitConfig {
                continuation,
                ..one_smoothness()
            };
            let outcome = fit_by(&runner, config);
            let trials = runner.trials.into_inner().unwrap();
            // The search's candidates use the frame searches' own weight; the fits of the
            // best fabric over every frame try the others, from the same guide.
            let weighted: Vec<_> = trials
                .iter()
                .filter(|(t, _)| t.lookahead.is_some())
                .collect();
            let weights: Vec<f64> = weighted.iter().filter_map(|(t, _)| t.lookahead).collect();
            assert!(
                weights.ends_with(&[1.0, 2.0, 3.0]) || weights.ends_with(&[0.5, 1.0, 2.0, 3.0]),
                "{weights:?}"
            );
            // They run a few at a time, each bounded by the lowest total of the fits before
            // it, the search's own among them where there is one (the stage covers every
            // frame): a fit that passes it cannot be kept.
            let known = trials
                .iter()
                .rev()
                .find(|(t, o)| {
                    t.lookahead.is_none() && t.fabric == outcome.fabric && o.abandoned_at.is_none()
                })
                .map(|(_, o)| o.total_error);
            let mut lowest = if one_stage { known } else { None };
            let mut bounded = 0;
            for batch in weighted.chunks(FITS_AT_ONCE) {
                assert!(batch.iter().all(|(t, _)| t.abandon_above == lowest));
                bounded += batch.len() * usize::from(lowest.is_some());
                let complete = batch.iter().filter(|(_, o)| o.failure.is_none());
                lowest = (complete.map(|(_, o)| o.total_error))
                    .chain(lowest)
                    .min_by(f64::total_cmp);
            }
            assert!(
                bounded >= weighted.len() - FITS_AT_ONCE,
                "{bounded} bounded"
            );
            let (kept, kept_outcome) = weighted
                .iter()
                .rev()
                .find(|(t, _)| t.lookahead == Some(2.0))
                .expect("a fit with weight 2");
            assert_eq!(outcome.fabric, kept.fabric);
            assert_eq!(outcome.best.frame_errors, kept_outcome.frame_errors);
            // Every trial's simulations are counted.
            let simulated: u64 = trials.iter().map(|(_, o)| o.evaluations).sum();
            assert_eq!(outcome.inner_evaluations, simulated);
        }
    }

    /// With rescue, the fits over every frame are one trial of all the frames that runs the
    /// weights as chains (but the search's own, where its stage's fit stands in for it);
    /// every other trial is a single fit, and after the last stage the chains' fit is the
    /// result.
    #[test]
    fn rescue_runs_the_fits_over_every_frame_as_chains_of_one_trial() {
        for continuation in [None, Some(Continuation::default())] {
            let one_stage = continuation.is_none();
            let (outcome, trials) = recorded_fit(FitConfig {
                continuation,
                rescue: true,
                ..one_smoothness()
            });
            let chained: Vec<_> = trials.iter().filter(|(t, _)| t.chains.is_some()).collect();
            let (last, last_outcome) = trials.last().expect("trials ran");
            let chains = last.chains.as_ref().expect("the last trial is chained");
            // A stage over every frame has its search's fit at weight 0.5 already.
            let weights: &[f64] = if one_stage {
                &[1.0, 2.0, 3.0]
            } else {
                &[0.5, 1.0, 2.0, 3.0]
            };
            assert_eq!(chains.lookaheads, weights);
            assert_eq!(chains.lost_error, FitConfig::default().lost_error());
            assert!(chained.iter().all(|(t, _)| t.lookahead.is_none()));
            assert!(trials
                .iter()
                .all(|(t, _)| t.chains.is_none() || t.frames == FRAMES));
            if !one_stage {
                assert_eq!(outcome.best.frame_errors, last_outcome.frame_errors);
            }
        }
    }

    #[test]
    fn the_search_simulates_a_coarse_cloth_and_the_result_the_scenes() {
        for continuation in [None, Some(Continuation::default())] {
            let (outcome, trials) = recorded_fit(FitConfig {
                continuation,
                search_resolution: Some(3),
                ..one_smoothness()
            });
            // The last trials are the result's fits, one per look-ahead weight, on the
            // scene's 4 × 4 grid; every trial before them, the search's, on a 3 × 3 one.
            let weights = FitConfig::default().lookaheads;
            let (search, fine) = trials.split_at(trials.len() - weights.len());
            assert!(search.len() > 10, "{} search trials", search.len());
            assert!(search.iter().all(|(t, _)| t.coarse == Some(3)));
            assert!(fine.iter().all(|(t, _)| t.coarse.is_none()));
            let fine_weights: Vec<f64> = fine.iter().filter_map(|(t, _)| t.lookahead).collect();
            assert_eq!(fine_weights, weights);
            // They start from the motion of the search's best, the last stage's best fit.
            let best = search
                .iter()
                .rev()
                .find(|(t, o)| t.fabric == outcome.fabric && o.abandoned_at.is_none())
                .expect("the best fabric's search trial");
            for (t, _) in fine {
                let guide = t.guide.as_deref().expect("a guide");
                assert_eq!(*guide, best.1.driven[..FOLLOWED as usize]);
            }
            assert!(fine
                .iter()
                .any(|(_, o)| o.frame_errors == outcome.best.frame_errors));
        }
    }

    /// On a scene without tracks an untracked search is the search: the same trials, no fits
    /// of the result's own.
    #[test]
    fn an_untracked_search_of_a_scene_without_tracks_changes_nothing() {
        let (outcome, trials) = recorded_fit(FitConfig::default());
        let (untracked, untracked_trials) = recorded_fit(FitConfig {
            untracked_search: true,
            ..FitConfig::default()
        });
        assert_eq!(untracked_trials, trials);
        assert!(trials.iter().all(|(t, _)| !t.untracked));
        assert_eq!(untracked.fabric, outcome.fabric);
        assert_eq!(untracked.best.frame_errors, outcome.best.frame_errors);
    }

    /// `data` with a `[print]` of weight 0.2 whose prints show nothing, or, if `frame_0`, the
    /// whole silhouette at frame 0 and nothing after it.
    fn with_print(mut data: SceneData, frame_0: bool) -> SceneData {
        data.scene.print = Some(PrintSettings {
            masks: "prints".into(),
            weight: 0.2,
        });
        let prints = data.masks.iter().map(|frames| {
            (frames.iter().enumerate())
                .map(|(k, m)| match k {
                    0 if frame_0 => m.clone(),
                    _ => BitMask::new(m.width(), m.height()),
                })
                .collect()
        });
        data.prints = Some(prints.collect());
        data
    }

    /// A fit that scored the print is judged by its silhouettes alone, as `lost_error` is set:
    /// the true motion follows the cloth through every frame although its print, against
    /// prints that vanish after frame 0, scores far above the threshold there.
    #[test]
    fn a_fit_that_scored_the_print_follows_as_far_as_its_silhouettes() {
        let frames = 20;
        let synth = clothfit_cloth::synth::lift_corner(&clothfit_cloth::synth::LiftCornerParams {
            resolution: 4,
            frames,
            image_size: (64, 48),
            ..Default::default()
        })
        .unwrap();
        let pose = Pose::default();
        let data = with_print(synth.render(&pose).unwrap().0, true);
        let observations = Arc::new(Observations::new(&data));
        let follow = Follow {
            scene: &data.scene,
            observations: &observations,
            lost_error: 0.05,
        };
        let trial = Trial::new(synth.fabric, pose, frames);
        let scored = |trial: &Trial| {
            let evaluator = trial.evaluator(&data.scene, &observations);
            let later = replay_errors(evaluator, &data.scene, &pose, &synth.driven).unwrap();
            let errors: Vec<f64> = std::iter::once(0.0).chain(later).collect();
            TrialOutcome {
                total_error: errors.iter().sum(),
                frame_errors: errors,
                driven: synth.driven.clone(),
                evaluations: 0,
                abandoned_at: None,
                failure: None,
            }
        };
        let printed = scored(&trial);
        assert_eq!(printed.frame_errors.len(), frames as usize);
        assert!(printed.frame_errors[1..].iter().all(|e| *e > 1.0));
        let silhouettes = follow.errors(&trial, &printed);
        assert!(silhouettes.iter().all(|e| *e < 1e-9), "{silhouettes:?}");
        assert_eq!(follow.motion(&trial, &printed).len(), frames as usize);
        // An unprinted fit's errors are the silhouettes' already.
        let unprinted = Trial {
            unprinted: true,
            ..trial
        };
        let outcome = scored(&unprinted);
        assert_eq!(outcome.frame_errors, silhouettes);
        assert_eq!(follow.errors(&unprinted, &printed), printed.frame_errors);
    }

    /// On a scene with a print the search's ranking trials score without it and its fits over
    /// every frame, which give the result, with it, so that the result needs no fits of its
    /// own; asked to, the ranking trials score it too.
    #[test]
    fn the_search_ranks_without_the_print_unless_asked_and_fits_every_frame_with_it() {
        let printed = with_print(super::super::small_lift_corner(FRAMES), false);
        let (outcome, trials) = recorded_fit(FitConfig::default());
        let (searched, searched_trials) = recorded_fit_of(&printed, FitConfig::default());
        // The stand-in ignores what it scores, so the fit is the plain scene's, flagged: the
        // trials over fewer frames rank fabrics, those over every frame give the result.
        assert_eq!(searched_trials.len(), trials.len());
        for ((t, o), plain) in searched_trials.iter().zip(&trials) {
            assert_eq!(t.unprinted, t.frames < FRAMES, "{t:?}");
            let unflagged = Trial {
                unprinted: false,
                ..t.clone()
            };
            assert_eq!(&(unflagged, o.clone()), plain);
        }
        assert!(searched_trials.iter().any(|(t, _)| t.unprinted));
        assert_eq!(searched.fabric, outcome.fabric);
        assert_eq!(searched.best.frame_errors, outcome.best.frame_errors);

        let (asked, asked_trials) = recorded_fit_of(
            &printed,
            FitConfig {
                print_search: true,
                ..FitConfig::default()
            },
        );
        // Scored everywhere, the same fabrics are tried and no fits of the result's own run;
        // only the guides, judged by the replayed silhouettes, differ.
        assert!(asked_trials.iter().all(|(t, _)| !t.unprinted));
        let fabrics = |trials: &[(Trial, TrialOutcome)]| -> Vec<(Fabric, u32)> {
            trials.iter().map(|(t, _)| (t.fabric, t.frames)).collect()
        };
        assert_eq!(fabrics(&asked_trials), fabrics(&trials));
        assert_eq!(asked.best.frame_errors, outcome.best.frame_errors);
    }

    /// The pilot and the candidates run at the search's own tolerance or smoothness; the fits
    /// over every frame, one per look-ahead weight, at the frame searches' own, and the
    /// search's best fit does not stand in for its weight's.
    #[test]
    fn the_search_ranks_fabrics_at_its_own_settings_and_the_result_at_the_frames() {
        type Own = fn(&Trial) -> Option<f64>;
        let smooth = InnerConfig {
            smoothness: 10.0,
            ..InnerConfig::default()
        };
        let cases: [(FitConfig, FitConfig, Own, f64); 2] = [
            (
                FitConfig {
                    search_tolerance: Some(0.004),
                    ..one_smoothness()
                },
                FitConfig {
                    search_tolerance: Some(FitConfig::default().inner.tolerance),
                    ..one_smoothness()
                },
                |t| t.tolerance,
                0.004,
            ),
            (
                FitConfig {
                    search_smoothness: Some(0.0),
                    inner: smooth.clone(),
                    ..one_smoothness()
                },
                FitConfig {
                    search_smoothness: Some(smooth.smoothness),
                    inner: smooth,
                    ..one_smoothness()
                },
                |t| t.smoothness,
                0.0,
            ),
        ];
        for (config, same, own, value) in cases {
            for continuation in [None, Some(Continuation::default())] {
                let (outcome, trials) = recorded_fit(FitConfig {
                    continuation,
                    ..config.clone()
                });
                let (fits, search): (Vec<_>, Vec<_>) =
                    trials.iter().partition(|(t, _)| t.lookahead.is_some());
                assert!(search.len() > 10, "{} search trials", search.len());
                assert!(search.iter().all(|(t, _)| own(t) == Some(value)));
                assert!(fits.iter().all(|(t, _)| own(t).is_none()));
                let weights: Vec<f64> = fits.iter().filter_map(|(t, _)| t.lookahead).collect();
                assert!(
                    weights.ends_with(&FitConfig::default().lookaheads),
                    "{weights:?}"
                );
                assert!(fits
                    .iter()
                    .any(|(_, o)| o.frame_errors == outcome.best.frame_errors));
            }
            // At the frame searches' own value, the search's best fit stands in again.
            let (_, trials) = recorded_fit(FitConfig {
                continuation: None,
                ..same
            });
            let weights: Vec<f64> = trials.iter().filter_map(|(t, _)| t.lookahead).collect();
            assert_eq!(weights, [1.0, 2.0, 3.0]);
        }
    }

    #[test]
    fn continuation_fits_the_fabric_to_the_frames_the_fit_follows() {
        let staged = fit_with(Some(Continuation {
            first_frames: 20,
            ..Continuation::default()
        }));
        let stretch = staged.fabric.get(FabricParam::Stretch);
        let bend = staged.fabric.get(FabricParam::Bend);
        assert!((stretch / 800.0 - 1.0).abs() < 0.05, "stretch {stretch}");
        assert!((bend / 0.02 - 1.0).abs() < 0.05, "bend {bend}");

        // Fitted to every frame at once, the lost frames pull the fabric away.
        let whole = fit_with(None);
        let stretch = whole.fabric.get(FabricParam::Stretch);
        assert!(stretch > 1600.0, "stretch {stretch}");
    }

    /// Scores the first stage's fits over every frame (the first `weights` trials over every
    /// frame) as following every frame, and every later trial over every frame as worse.
    struct FirstWholeBest {
        runner: LostTail,
        whole: std::sync::atomic::AtomicUsize,
        weights: usize,
    }

    impl TrialRunner for FirstWholeBest {
        fn run(&self, trial: Trial) -> impl Future<Output = TrialOutcome> + Send {
            let mut outcome = (self.runner.run(trial.clone()))
                .now_or_never()
                .expect("the stand-in answers at once");
            if trial.frames == FRAMES {
                let first = self.whole.fetch_add(1, Ordering::Relaxed) < self.weights;
                let error = if first { 0.001 } else { 0.002 };
                outcome.frame_errors = vec![error; FRAMES as usize];
                outcome.total_error = error * f64::from(FRAMES);
            }
            std::future::ready(outcome)
        }
    }

    #[test]
    fn an_earlier_stages_fit_over_every_frame_that_scores_lower_is_kept() {
        let runner = FirstWholeBest {
            runner: lost_tail(),
            whole: Default::default(),
            weights: FitConfig::default().lookaheads.len(),
        };
        let outcome = fit_by(&runner, FitConfig::default());
        let whole = runner.whole.into_inner();
        assert!(
            whole > FitConfig::default().lookaheads.len(),
            "a second stage ran: {whole} trials over every frame"
        );
        assert_eq!(outcome.best.frame_errors, vec![0.001; FRAMES as usize]);
    }

    /// Scales the errors of the fits over every frame: by 0.8 without smoothness and with
    /// look-ahead 3, by 0.5 with smoothness 10 and look-ahead 2.
    struct SmoothedTwoBest(Recorded);

    impl TrialRunner for SmoothedTwoBest {
        fn run(&self, trial: Trial) -> impl Future<Output = TrialOutcome> + Send {
            let scale = match (trial.smoothness, trial.lookahead) {
                (None, Some(3.0)) => 0.8,
                (Some(10.0), Some(2.0)) => 0.5,
                _ => 1.0,
            };
            let mut outcome = (self.0.run(trial))
                .now_or_never()
                .expect("the stand-in answers at once");
            outcome.frame_errors.iter_mut().for_each(|e| *e *= scale);
            outcome.total_error *= scale;
            std::future::ready(outcome)
        }
    }

    #[test]
    fn the_fits_over_every_frame_run_each_smoothness_with_each_look_ahead() {
        let runner = SmoothedTwoBest(Recorded {
            runner: lost_tail(),
            trials: Mutex::new(Vec::new()),
        });
        let config = FitConfig {
            continuation: None,
            result_smoothness: vec![0.0, 10.0],
            ..FitConfig::default()
        };
        let outcome = fit_by(&runner, config);
        let trials = runner.0.trials.into_inner().unwrap();
        let fits: Vec<(Option<f64>, Option<f64>)> = trials
            .iter()
            .filter(|(t, _)| t.lookahead.is_some())
            .map(|(t, _)| (t.lookahead, t.smoothness))
            .collect();
        // The search's own fit stands in for look-ahead 0.5 without smoothness.
        let mut expected: Vec<_> = [1.0, 2.0, 3.0].map(|w| (Some(w), None)).to_vec();
        expected.extend([0.5, 1.0, 2.0, 3.0].map(|w| (Some(w), Some(10.0))));
        assert_eq!(fits, expected);
        let fit = |smoothness, lookahead| {
            trials
                .iter()
                .find(|(t, _)| t.smoothness == smoothness && t.lookahead == Some(lookahead))
                .expect("the fit ran")
        };
        let halved: Vec<f64> = (fit(Some(10.0), 2.0).1.frame_errors.iter())
            .map(|e| e * 0.5)
            .collect();
        assert_eq!(outcome.best.frame_errors, halved);
        // Two at a time, the unsmoothed fits first, each pair bounded by the lowest total
        // of the fits before it: the first pair by the search's own fit, the next (look-ahead
        // 3 and the first smoothed fit) by the same, the next by look-ahead 3's, the lowest
        // unsmoothed fit, and the last by the smoothed look-ahead 2's.
        assert_eq!(FITS_AT_ONCE, 2);
        let (_, unscaled) = fit(None, 1.0);
        let bound = |smoothness, w| fit(smoothness, w).0.abandon_above;
        for (smoothness, w) in [(None, 1.0), (None, 2.0), (None, 3.0), (Some(10.0), 0.5)] {
            assert_eq!(bound(smoothness, w), Some(unscaled.total_error));
        }
        let lowest = fit(None, 3.0).1.total_error * 0.8;
        for w in [1.0, 2.0] {
            assert_eq!(bound(Some(10.0), w), Some(lowest));
        }
        let lowest = fit(Some(10.0), 2.0).1.total_error * 0.5;
        assert_eq!(bound(Some(10.0), 3.0), Some(lowest));
    }

    #[test]
    fn a_stage_grows_to_the_frames_the_best_fabric_follows() {
        let c = Continuation::default();
        let mut errors = vec![0.01; 60];
        errors.extend([0.2; 40]);
        assert_eq!(c.next_stage(40, &errors), Some(60));
        // 60 frames is not enough growth over 50.
        assert_eq!(c.next_stage(50, &errors), None);
        errors[45] = f64::NAN;
        assert_eq!(c.next_stage(30, &errors), Some(45));
        assert_eq!(c.next_stage(40, &[0.01; 100]), Some(100));
        // However small the growth asked for, a stage never repeats.
        let any = Continuation { growth: 0.5, ..c };
        assert_eq!(any.next_stage(60, &errors), None);
    }

    #[test]
    fn pose_trials_run_until_the_cloth_has_moved() {
        let frames = 100;
        let data = super::super::small_lift_corner(frames);
        let observations = Arc::new(Observations::new(&data));
        let pose = Pose::default();
        let trial_frames = |frames| pose_trial_frames(&data.scene, &observations, &pose, frames);
        let resting = data.scene.grid.flat_positions(&pose);
        let mut scorer = FrameScorer::shared(Arc::clone(&observations));
        let mut moved = |frame| scorer.fit_error(frame, &resting).unwrap();
        let n = trial_frames(frames);
        assert!(n > POSE_TRIAL_FRAMES && n < frames, "{n} frames");
        assert!(moved(n - 1) >= POSE_MOTION_ERROR);
        assert!(moved(n - 2) < POSE_MOTION_ERROR);
        // A clip that ends before the cloth has moved that far runs whole.
        assert_eq!(trial_frames(n - 1), n - 1);
        assert_eq!(trial_frames(5), 5);
    }
}
