//! Jobs: accepted after a full check of their scene, stored before the caller hears their id,
//! run as two-layer fits whose trials go through the worker pool, and resumed from their
//! checkpoint when the coordinator restarts.

use std::collections::HashMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use clothfit_cloth::io::load_scene_from;
use clothfit_cloth::pipeline::Observations;
use clothfit_cloth::scene::{SceneData, SceneError};
use clothfit_proto::{self as pb, bundle_files, frames_of, required, scene_id, ConversionError};
use tokio::sync::{watch, OwnedSemaphorePermit, Semaphore};
use tonic::Status;
use tracing::{error, info, info_span, warn};

use crate::fit::{fabric_at, fit, FitConfig, FitOutcome, StepMemo};

use super::dispatch::Dispatcher;
use super::limits::{JobSlots, Limits};
use super::remote_trials::{FrameSteps, RemoteTrials};
use super::store::{Store, StoreError};
use super::wire;

/// Longest job name accepted.
const MAX_NAME: usize = 200;

/// The scenes of live jobs, decoded once, for workers that need them.
#[derive(Default)]
pub struct SceneCache {
    bundles: Mutex<HashMap<String, Arc<pb::SceneBundle>>>,
}

impl SceneCache {
    pub fn get(&self, store: &Store, id: &str) -> Option<Arc<pb::SceneBundle>> {
        let mut map = self.bundles.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(b) = map.get(id) {
            return Some(Arc::clone(b));
        }
        let bundle = Arc::new(store.scene(id).ok().flatten()?);
        map.insert(id.to_string(), Arc::clone(&bundle));
        Some(bundle)
    }
}

struct Live {
    cancel: Arc<AtomicBool>,
    updates: watch::Sender<pb::Job>,
}

/// Every job of the coordinator.
pub struct Jobs {
    store: Arc<Store>,
    pool: Dispatcher,
    scenes: Arc<SceneCache>,
    live: Mutex<HashMap<String, Live>>,
    limits: Limits,
    slots: JobSlots,
}

fn now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

fn internal(e: StoreError) -> Status {
    error!("{e}");
    Status::internal(e.to_string())
}

pub fn is_finished(state: i32) -> bool {
    matches!(
        pb::JobState::try_from(state),
        Ok(pb::JobState::Succeeded | pb::JobState::Failed | pb::JobState::Cancelled)
    )
}

/// Decodes and checks a submitted scene with every check of a scene directory.
pub fn decode_scene(bundle: &pb::SceneBundle) -> Result<SceneData, Status> {
    let files = bundle_files(bundle, Path::new("scene"))
        .map_err(|e| Status::invalid_argument(format!("scene.{e}")))?;
    load_scene_from(&files).map_err(|e| {
        // A silhouette whose content is wrong is named by its field, as other bundle defects are.
        let field = silhouette_of(&e).and_then(|(camera, frame)| {
            bundle
                .silhouettes
                .iter()
                .position(|s| s.camera == camera && s.frame == frame)
        });
        match field {
            Some(k) => Status::invalid_argument(format!("scene.silhouettes[{k}].png: {e}")),
            None => Status::invalid_argument(e.to_string()),
        }
    })
}

/// The camera and frame of the silhouette whose content `e` rejects, if any.
fn silhouette_of(e: &SceneError) -> Option<(&str, u32)> {
    match e {
        SceneError::MaskDecode { camera, frame, .. }
        | SceneError::MaskSize { camera, frame, .. } => Some((camera, *frame)),
        SceneError::EmptyFirstMask { camera, .. } => Some((camera, 0)),
        _ => None,
    }
}

impl Jobs {
    pub fn new(
        store: Arc<Store>,
        pool: Dispatcher,
        scenes: Arc<SceneCache>,
        limits: Limits,
    ) -> Arc<Jobs> {
        Arc::new(Jobs {
            store,
            pool,
            scenes,
            live: Mutex::new(HashMap::new()),
            limits,
            slots: JobSlots::new(limits.max_jobs),
        })
    }

    fn live(&self) -> MutexGuard<'_, HashMap<String, Live>> {
        self.live.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Checks, stores and starts a job; returns its id.
    pub async fn submit(self: &Arc<Self>, request: pb::SubmitJobRequest) -> Result<String, Status> {
        let bundle = request
            .scene
            .ok_or_else(|| Status::invalid_argument("scene: is missing"))?;
        if request.name.chars().count() > MAX_NAME {
            return Err(Status::invalid_argument(format!(
                "name: longer than {MAX_NAME} characters"
            )));
        }
        self.limits.check_scene(&bundle)?;
        let slot = self.slots.admit()?;
        let options = request.options.unwrap_or_default();
        let (bundle, data) = tokio::task::spawn_blocking(move || {
            let data = decode_scene(&bundle)?;
            Ok::<_, Status>((bundle, data))
        })
        .await
        .map_err(|e| Status::internal(format!("checking the scene: {e}")))??;
        check_options(&options, data.scene.frames)?;

        let scene = scene_id(&bundle);
        self.store.put_scene(&scene, &bundle).map_err(internal)?;
        let id = format!("job-{:016x}", rand::random::<u64>());
        let config = fit_config(&options);
        let now = now_ms();
        let job = pb::Job {
            id: id.clone(),
            name: request.name,
            state: pb::JobState::Queued as i32,
            max_evaluations: config.outer.max_evaluations.unwrap_or(0),
            created_unix_ms: now,
            updated_unix_ms: now,
            ..Default::default()
        };
        self.store
            .put_job(&pb::StoredJob {
                job: Some(job),
                options: Some(options),
                scene_id: scene,
            })
            .map_err(internal)?;
        info!(job = %id, "job accepted");
        self.start(&id, Some(data), Some(slot))?;
        Ok(id)
    }

    /// Restarts the jobs a previous run of the coordinator left unfinished.
    pub fn resume_all(self: &Arc<Self>) -> Result<usize, StoreError> {
        let mut resumed = 0;
        for stored in self.store.jobs()? {
            let Some(job) = &stored.job else { continue };
            if is_finished(job.state) {
                continue;
            }
            info!(job = %job.id, "resuming job from its checkpoint");
            if let Err(e) = self.start(&job.id, None, self.slots.resume()) {
                warn!(job = %job.id, "cannot resume: {}", e.message());
            } else {
                resumed += 1;
            }
        }
        Ok(resumed)
    }

    /// Runs a stored job on a blocking thread; `data` is its decoded scene when at hand, and
    /// `slot` its place among the unfinished jobs (`--max-jobs`), held until it finishes.
    fn start(
        self: &Arc<Self>,
        id: &str,
        data: Option<SceneData>,
        slot: Option<OwnedSemaphorePermit>,
    ) -> Result<(), Status> {
        let stored = self
            .store
            .job(id)
            .map_err(internal)?
            .ok_or_else(|| Status::not_found(format!("job_id: no job {id:?}")))?;
        let job = stored.job.clone().unwrap_or_default();
        let (updates, _) = watch::channel(job.clone());
        let cancel = Arc::new(AtomicBool::new(false));
        self.live().insert(
            id.to_string(),
            Live {
                cancel: Arc::clone(&cancel),
                updates: updates.clone(),
            },
        );
        let this = Arc::clone(self);
        let id = id.to_string();
        tokio::task::spawn_blocking(move || {
            // The fit's own logs (and the trials' on this thread) carry the job's id.
            let _span = info_span!("job", job = %id).entered();
            let finished = this.run(&stored, data, &updates, cancel);
            // Freed before watchers hear the job ended, so one that submits on hearing it
            // finds the slot free.
            drop(slot);
            this.finish(&id, finished);
        });
        Ok(())
    }

    fn run(
        &self,
        stored: &pb::StoredJob,
        data: Option<SceneData>,
        updates: &watch::Sender<pb::Job>,
        cancel: Arc<AtomicBool>,
    ) -> Result<FitOutcome, String> {
        let data = match data {
            Some(d) => d,
            None => {
                let bundle = self
                    .scenes
                    .get(&self.store, &stored.scene_id)
                    .ok_or_else(|| format!("the store lost scene {}", stored.scene_id))?;
                decode_scene(&bundle).map_err(|e| e.message().to_string())?
            }
        };
        let options = stored.options.clone().unwrap_or_default();
        let config = fit_config(&options);
        let base = stored.job.clone().unwrap_or_default();
        let started = Instant::now();
        let running = pb::Job {
            state: pb::JobState::Running as i32,
            updated_unix_ms: now_ms(),
            ..base.clone()
        };
        self.save(stored, &running);
        updates.send_replace(running.clone());

        let runner = RemoteTrials {
            pool: self.pool.clone(),
            store: Arc::clone(&self.store),
            job: base.id.clone(),
            scene_id: stored.scene_id.clone(),
            inner: wire::inner_settings(&config.inner),
            frame_steps: options.frame_steps.unwrap_or(true).then(|| FrameSteps {
                scene: Arc::new(data.scene.clone()),
                observations: Arc::new(Observations::new(&data)),
                inner: config.inner.clone(),
                memo: StepMemo::default(),
            }),
            driven_points: data.scene.driven.len(),
            cancel: Arc::clone(&cancel),
            room: Arc::new(Semaphore::new(self.limits.max_queued.max(1))),
            next_id: AtomicU64::new(1),
            replayed: AtomicU64::new(0),
        };
        let progress = {
            let (updates, stored, store) =
                (updates.clone(), stored.clone(), Arc::clone(&self.store));
            let scene = data.scene.clone();
            move |p: &crate::apps::Progress| {
                let best_fabric = p
                    .best_x
                    .as_ref()
                    .map(|x| pb::Fabric::from(&fabric_at(&scene, x)));
                let job = pb::Job {
                    evaluations: p.evaluations,
                    best_error: p.best_value,
                    best_fabric,
                    updated_unix_ms: now_ms(),
                    elapsed_s: base.elapsed_s + started.elapsed().as_secs_f64(),
                    ..running.clone()
                };
                let record = pb::StoredJob {
                    job: Some(job.clone()),
                    ..stored.clone()
                };
                if let Err(e) = store.put_job(&record) {
                    warn!("cannot record progress: {e}");
                }
                updates.send_replace(job);
            }
        };
        let outcome = fit(&data, &config, &runner, progress, cancel).map_err(|e| e.to_string());
        let replayed = runner.replayed.load(Ordering::Relaxed);
        if replayed > 0 {
            info!(job = %base.id, replayed, "trials answered from the checkpoint");
        }
        let outcome = outcome?;
        let result = fit_result(&outcome);
        self.store
            .put_result(&base.id, &result)
            .map_err(|e| e.to_string())?;
        Ok(outcome)
    }

    /// Records how a job ended and tells its watchers.
    fn finish(&self, id: &str, finished: Result<FitOutcome, String>) {
        let Some(live) = self.live().remove(id) else {
            return;
        };
        let Ok(Some(stored)) = self.store.job(id) else {
            error!(job = %id, "the job's record is gone");
            return;
        };
        let mut job = live.updates.borrow().clone();
        let cancelled = live.cancel.load(Ordering::Relaxed);
        match &finished {
            Ok(outcome) => {
                job.state = if outcome.cancelled {
                    pb::JobState::Cancelled
                } else {
                    pb::JobState::Succeeded
                } as i32;
                job.evaluations = outcome.outer_evaluations;
                job.best_error = Some(outcome.best.total_error);
                job.best_fabric = Some(pb::Fabric::from(&outcome.fabric));
                if outcome.cancelled {
                    job.message = "cancelled; the result is the best found until then".into();
                }
            }
            Err(reason) if cancelled => {
                job.state = pb::JobState::Cancelled as i32;
                job.message = format!("cancelled before a result: {reason}");
            }
            Err(reason) => {
                job.state = pb::JobState::Failed as i32;
                job.message = reason.clone();
            }
        }
        job.updated_unix_ms = now_ms();
        info!(job = %id, state = ?pb::JobState::try_from(job.state), "job finished");
        self.save(&stored, &job);
        live.updates.send_replace(job);
    }

    fn save(&self, stored: &pb::StoredJob, job: &pb::Job) {
        let record = pb::StoredJob {
            job: Some(job.clone()),
            ..stored.clone()
        };
        if let Err(e) = self.store.put_job(&record) {
            error!(job = %job.id, "cannot record the job: {e}");
        }
    }

    pub fn get(&self, id: &str) -> Result<pb::Job, Status> {
        if let Some(live) = self.live().get(id) {
            return Ok(live.updates.borrow().clone());
        }
        self.store
            .job(id)
            .map_err(internal)?
            .and_then(|s| s.job)
            .ok_or_else(|| Status::not_found(format!("job_id: no job {id:?}")))
    }

    /// A receiver of the job's updates, or its final state when it is not running.
    pub fn watch(&self, id: &str) -> Result<Result<watch::Receiver<pb::Job>, pb::Job>, Status> {
        if let Some(live) = self.live().get(id) {
            return Ok(Ok(live.updates.subscribe()));
        }
        self.get(id).map(Err)
    }

    pub fn list(&self) -> Result<Vec<pb::Job>, Status> {
        let mut jobs: Vec<pb::Job> = self
            .store
            .jobs()
            .map_err(internal)?
            .into_iter()
            .filter_map(|s| s.job)
            .map(|j| self.get(&j.id).unwrap_or(j))
            .collect();
        jobs.sort_by(|a, b| {
            b.created_unix_ms
                .cmp(&a.created_unix_ms)
                .then(a.id.cmp(&b.id))
        });
        Ok(jobs)
    }

    pub fn cancel(&self, id: &str) -> Result<pb::Job, Status> {
        if let Some(live) = self.live().get(id) {
            live.cancel.store(true, Ordering::Relaxed);
            info!(job = %id, "cancelling");
            return Ok(live.updates.borrow().clone());
        }
        let job = self.get(id)?;
        Err(Status::failed_precondition(format!(
            "job_id: job {id:?} has already finished ({})",
            state_name(job.state)
        )))
    }

    pub fn result(&self, id: &str) -> Result<pb::JobResult, Status> {
        let job = self.get(id)?;
        if !is_finished(job.state) {
            return Err(Status::failed_precondition(format!(
                "job_id: job {id:?} has not finished ({})",
                state_name(job.state)
            )));
        }
        let fit = self.store.result(id).map_err(internal)?.ok_or_else(|| {
            Status::failed_precondition(format!(
                "job_id: job {id:?} has no result ({}: {})",
                state_name(job.state),
                job.message
            ))
        })?;
        let stored = self
            .store
            .job(id)
            .map_err(internal)?
            .ok_or_else(|| Status::not_found(format!("job_id: no job {id:?}")))?;
        let scene = self.store.scene(&stored.scene_id).map_err(internal)?;
        Ok(pb::JobResult {
            job: Some(job),
            scene,
            fit: Some(fit),
        })
    }
}

pub fn state_name(state: i32) -> &'static str {
    match pb::JobState::try_from(state) {
        Ok(pb::JobState::Queued) => "queued",
        Ok(pb::JobState::Running) => "running",
        Ok(pb::JobState::Succeeded) => "succeeded",
        Ok(pb::JobState::Failed) => "failed",
        Ok(pb::JobState::Cancelled) => "cancelled",
        _ => "unknown",
    }
}

/// Most look-ahead (or result smoothness) weights a job may ask for: each is a whole inner
/// fit.
const MAX_LOOKAHEADS: usize = 8;

/// Rejects options a fit of a scene of `scene_frames` frames cannot run, naming the option.
pub fn check_options(o: &pb::JobOptions, scene_frames: u32) -> Result<(), Status> {
    if let Some(f) = o.frames {
        if f == 0 || f > scene_frames {
            return Err(Status::invalid_argument(format!(
                "options.frames: must be in 1..={scene_frames}, got {f}"
            )));
        }
    }
    if o.max_evaluations == Some(0) {
        return Err(Status::invalid_argument(
            "options.max_evaluations: must be >= 1",
        ));
    }
    for (name, weights) in [
        ("lookaheads", &o.lookaheads),
        ("result_smoothness", &o.result_smoothness),
    ] {
        if weights.len() > MAX_LOOKAHEADS {
            return Err(Status::invalid_argument(format!(
                "options.{name}: at most {MAX_LOOKAHEADS}, got {}",
                weights.len()
            )));
        }
        for (k, &w) in weights.iter().enumerate() {
            wire::non_negative(w, &format!("options.{name}[{k}]"))
                .map_err(|e| Status::invalid_argument(e.to_string()))?;
        }
    }
    for (name, t) in [
        ("frame_tolerance", o.frame_tolerance),
        ("search_frame_tolerance", o.search_frame_tolerance),
    ] {
        if let Some(t) = t.filter(|t| !(t.is_finite() && *t > 0.0)) {
            return Err(Status::invalid_argument(format!(
                "options.{name}: must be a finite number of metres > 0, got {t}"
            )));
        }
    }
    for (name, w) in [
        ("options.smoothness", o.smoothness),
        ("options.search_smoothness", o.search_smoothness),
    ] {
        if let Some(w) = w {
            wire::non_negative(w, name).map_err(|e| Status::invalid_argument(e.to_string()))?;
        }
    }
    if o.search_resolution == Some(1) {
        return Err(Status::invalid_argument(
            "options.search_resolution: must be 0 (the scene's grid) or >= 2, got 1",
        ));
    }
    Ok(())
}

/// The fit a job's options ask for.
pub fn fit_config(o: &pb::JobOptions) -> FitConfig {
    let mut config = FitConfig {
        frames: o.frames,
        ..FitConfig::default()
    };
    if let Some(m) = o.max_evaluations {
        config.outer.max_evaluations = Some(u64::from(m));
    }
    if let Some(e) = o.early_abandon {
        config.early_abandon = e;
    }
    if let Some(w) = o.warm_start {
        config.inner.warm_start = w;
    }
    if let Some(a) = o.adaptive_step {
        config.inner.adaptive_step = a;
    }
    if let Some(g) = o.guide {
        config.guide = g;
    }
    if let Some(d) = o.deterministic {
        config.outer.deterministic = d;
    }
    if o.continuation == Some(false) {
        config.continuation = None;
    }
    if !o.lookaheads.is_empty() {
        config.lookaheads.clone_from(&o.lookaheads);
    }
    // A smoothness weight asked for alone holds for every frame search, the result's too.
    if !o.result_smoothness.is_empty() {
        config.result_smoothness.clone_from(&o.result_smoothness);
    } else if o.smoothness.is_some() {
        config.result_smoothness.clear();
    }
    if let Some(side) = o.search_resolution {
        config.search_resolution = (side > 0).then_some(side);
    }
    if let Some(wave) = o.frame_wave {
        config.inner.wave = (wave > 0).then_some(wave as usize);
    }
    if let Some(t) = o.frame_tolerance {
        config.inner.tolerance = t;
    }
    config.search_tolerance = o.search_frame_tolerance;
    if let Some(r) = o.rescue {
        config.rescue = r;
    }
    if let Some(p) = o.print_search {
        config.print_search = p;
    }
    if let Some(u) = o.untracked_search {
        config.untracked_search = u;
    }
    if let Some(w) = o.smoothness {
        config.inner.smoothness = w;
    }
    config.search_smoothness = o.search_smoothness;
    if let Some(c) = o.cache {
        (config.outer.cache, config.inner.cache) = (c, c);
    }
    if let Some(m) = o.memo {
        config.inner.memo = m;
    }
    config
}

/// A fit's outcome as the API's result.
pub fn fit_result(o: &FitOutcome) -> pb::FitResult {
    let particles = o.best.positions.first().map_or(0, Vec::len);
    pb::FitResult {
        fabric: Some(pb::Fabric::from(&o.fabric)),
        pose: Some(pb::Pose::from(&o.pose)),
        estimated_pose: o.pose_estimate.as_ref().map(|e| pb::Pose::from(&e.pose)),
        frames: o.best.frame_errors.len() as u32,
        frame_errors: o.best.frame_errors.clone(),
        driven_points: o.best.driven.first().map_or(0, Vec::len) as u32,
        driven: o.best.driven.iter().flat_map(|d| wire::vec3s(d)).collect(),
        particles: particles as u32,
        positions: o
            .best
            .positions
            .iter()
            .flatten()
            .flat_map(|p| [p.x, p.y, p.z])
            .collect(),
        outer_evaluations: o.outer_evaluations,
        abandoned: o.abandoned,
        inner_evaluations: o.inner_evaluations,
        history: o
            .history
            .iter()
            .map(|h| pb::HistoryPoint {
                evaluation: h.evaluation,
                elapsed_s: h.elapsed.as_secs_f64(),
                best_value: h.best_value,
            })
            .collect(),
        wall_s: o.wall.as_secs_f64(),
        cancelled: o.cancelled,
    }
}

/// The API's result as a fit outcome (the inverse of [`fit_result`]), checked: a result that
/// does not add up is an error naming the field.
pub fn fit_outcome(r: &pb::FitResult) -> Result<FitOutcome, ConversionError> {
    use clothfit_cloth::math::Vec3;
    use clothfit_cloth::model::{Fabric, Pose};

    let fabric =
        Fabric::try_from(required(&r.fabric, "fabric")?).map_err(|e| e.within("fabric"))?;
    let pose = Pose::try_from(required(&r.pose, "pose")?).map_err(|e| e.within("pose"))?;
    let estimated = r
        .estimated_pose
        .as_ref()
        .map(Pose::try_from)
        .transpose()
        .map_err(|e| e.within("estimated_pose"))?;
    let frames = r.frames as usize;
    let (points, particles) = (r.driven_points as usize, r.particles as usize);
    if r.frame_errors.len() != frames
        || r.driven.len() != frames * points
        || r.positions.len() != frames * particles * 3
    {
        return Err(ConversionError::new(
            "frames",
            format!(
                "{frames} frames do not match {} errors, {} driven positions, {} coordinates",
                r.frame_errors.len(),
                r.driven.len(),
                r.positions.len()
            ),
        ));
    }
    let driven = r
        .driven
        .iter()
        .map(Vec3::try_from)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.within("driven"))?;
    let positions: Vec<Vec3> = r
        .positions
        .chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect();
    let rows = |v: &[Vec3], n: usize| {
        if n == 0 {
            vec![Vec::new(); frames]
        } else {
            frames_of(v, n)
        }
    };
    Ok(FitOutcome {
        fabric,
        pose,
        pose_estimate: estimated.map(|pose| crate::fit::PoseEstimate {
            pose,
            error: f64::NAN,
            evaluations: 0,
        }),
        best: crate::fit::InnerFit {
            total_error: r.frame_errors.iter().sum(),
            frame_errors: r.frame_errors.clone(),
            driven: rows(&driven, points),
            positions: rows(&positions, particles),
            evaluations: 0,
            abandoned_at: None,
            failure: None,
        },
        outer_evaluations: r.outer_evaluations,
        abandoned: r.abandoned,
        inner_evaluations: r.inner_evaluations,
        history: r
            .history
            .iter()
            .map(|h| crate::apps::HistoryEntry {
                evaluation: h.evaluation,
                elapsed: std::time::Duration::from_secs_f64(h.elapsed_s.max(0.0)),
                best_value: h.best_value,
            })
            .collect(),
        wall: std::time::Duration::from_secs_f64(r.wall_s.max(0.0)),
        cancelled: r.cancelled,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_tolerance_sets_the_frame_searches_step_tolerance() {
        let default = fit_config(&pb::JobOptions::default());
        assert_eq!(
            default.inner.tolerance,
            crate::fit::InnerConfig::default().tolerance
        );
        let coarse = fit_config(&pb::JobOptions {
            frame_tolerance: Some(0.004),
            ..Default::default()
        });
        assert_eq!(coarse.inner.tolerance, 0.004);
        let ok = |t| {
            check_options(
                &pb::JobOptions {
                    frame_tolerance: Some(t),
                    ..Default::default()
                },
                10,
            )
        };
        assert!(ok(0.004).is_ok());
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(ok(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_smoothness_weighs_the_frame_searches_acceleration() {
        let default = fit_config(&pb::JobOptions::default());
        assert_eq!(
            default.inner.smoothness,
            crate::fit::InnerConfig::default().smoothness
        );
        assert_eq!(default.search_smoothness, None);
        let with = |w, search| pb::JobOptions {
            smoothness: Some(w),
            search_smoothness: search,
            ..Default::default()
        };
        let config = fit_config(&with(30.0, Some(0.0)));
        assert_eq!(config.inner.smoothness, 30.0);
        assert_eq!(config.search_smoothness, Some(0.0));
        assert_eq!(config.final_smoothness(), [30.0]);
        assert_eq!(default.final_smoothness(), [0.0, 10.0]);
        let both = fit_config(&pb::JobOptions {
            smoothness: Some(30.0),
            result_smoothness: vec![0.0, 5.0],
            ..Default::default()
        });
        assert_eq!(both.final_smoothness(), [0.0, 5.0]);
        assert!(check_options(&with(0.0, Some(0.0)), 10).is_ok());
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            for (options, name) in [
                (with(bad, None), "options.smoothness"),
                (with(1.0, Some(bad)), "options.search_smoothness"),
            ] {
                let e = check_options(&options, 10).expect_err("a bad smoothness");
                assert!(e.message().contains(name), "{}", e.message());
            }
        }
    }

    /// Rescue, the untracked search and the printed search are off unless a job asks for
    /// them.
    #[test]
    fn rescue_and_the_untracked_and_printed_searches_are_off_unless_asked_for() {
        let set = |r| {
            let config = fit_config(&pb::JobOptions {
                rescue: r,
                untracked_search: r,
                print_search: r,
                ..Default::default()
            });
            [config.rescue, config.untracked_search, config.print_search]
        };
        assert_eq!(
            [set(None), set(Some(false)), set(Some(true))],
            [[false; 3], [false; 3], [true; 3]]
        );
    }

    #[test]
    fn a_search_frame_tolerance_sets_the_searchs_trials_tolerance_alone() {
        assert_eq!(
            fit_config(&pb::JobOptions::default()).search_tolerance,
            None
        );
        let config = fit_config(&pb::JobOptions {
            search_frame_tolerance: Some(0.004),
            ..Default::default()
        });
        assert_eq!(config.search_tolerance, Some(0.004));
        assert_eq!(
            config.inner.tolerance,
            crate::fit::InnerConfig::default().tolerance
        );
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let options = pb::JobOptions {
                search_frame_tolerance: Some(bad),
                ..Default::default()
            };
            let e = check_options(&options, 10).expect_err("rejected");
            assert!(
                e.message().contains("options.search_frame_tolerance"),
                "{bad}: {}",
                e.message()
            );
        }
    }
}
