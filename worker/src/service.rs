//! The `Worker` gRPC service and the server around it.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use clothfit_cloth::dynamics::ClothState;
use clothfit_coordinator::fit::{fit_frames, run_step, Trial, TrialOutcome};
use clothfit_coordinator::service::{decode_scene, wire, JOB_HEADER, WORKER_HEADER};
use clothfit_proto::security::{ClientSecurity, ServerSecurity};
use clothfit_proto::worker_server::{Worker, WorkerServer};
use clothfit_proto::{self as pb, scene_id};
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tonic::{Request, Response, Status};
use tracing::{debug, info, info_span, Instrument, Span};

use crate::scene_cache::{LoadedScene, SceneCache};
use crate::step_cache::StepCache;

/// How a worker runs.
#[derive(Clone, Debug)]
pub struct WorkerOptions {
    /// Candidates evaluated at once.
    pub threads: usize,
    /// Bound on the estimated memory of cached scenes; frame steps' start states get a
    /// quarter of it again.
    pub max_cache_bytes: usize,
    /// Largest message accepted or sent.
    pub max_message_bytes: usize,
    /// TLS and the token required of callers (the coordinator).
    pub server_security: ServerSecurity,
    /// How to reach the coordinator when registering.
    pub coordinator_security: ClientSecurity,
}

impl Default for WorkerOptions {
    fn default() -> Self {
        WorkerOptions {
            threads: 1,
            max_cache_bytes: 1 << 30,
            max_message_bytes: 256 << 20,
            server_security: ServerSecurity::default(),
            coordinator_security: ClientSecurity::default(),
        }
    }
}

/// The worker's service state. Cheap to clone.
#[derive(Clone)]
pub struct WorkerService {
    scenes: Arc<SceneCache>,
    steps: Arc<StepCache>,
    slots: Arc<Semaphore>,
    options: WorkerOptions,
}

impl WorkerService {
    pub fn new(options: WorkerOptions) -> WorkerService {
        WorkerService {
            scenes: Arc::new(SceneCache::new(options.max_cache_bytes)),
            steps: Arc::new(StepCache::new(options.max_cache_bytes / 4)),
            slots: Arc::new(Semaphore::new(options.threads.max(1))),
            options,
        }
    }

    pub fn scenes(&self) -> &SceneCache {
        &self.scenes
    }
}

/// A span for one call, with the job and the worker id the coordinator tagged it with.
fn call_span(name: &'static str, metadata: &tonic::metadata::MetadataMap) -> Span {
    let tag = |key: &str| {
        metadata
            .get(key)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("-")
            .to_string()
    };
    info_span!("call", call = name, job = %tag(JOB_HEADER), worker = %tag(WORKER_HEADER))
}

/// Sets the flag when dropped: a call the client gave up on stops its simulations.
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

#[tonic::async_trait]
impl Worker for WorkerService {
    async fn load_scene(
        &self,
        request: Request<pb::LoadSceneRequest>,
    ) -> Result<Response<pb::LoadSceneResponse>, Status> {
        let span = call_span("load_scene", request.metadata());
        let bundle = request
            .into_inner()
            .scene
            .ok_or_else(|| Status::invalid_argument("scene: is missing"))?;
        let id = scene_id(&bundle);
        if self.scenes.get(&id).is_none() {
            let data = tokio::task::spawn_blocking(move || decode_scene(&bundle))
                .await
                .map_err(|e| Status::internal(e.to_string()))??;
            self.scenes
                .insert(id.clone(), Arc::new(LoadedScene::new(data)));
            span.in_scope(|| info!(scene = %id, "scene loaded"));
        }
        Ok(Response::new(pb::LoadSceneResponse { scene_id: id }))
    }

    async fn evaluate(
        &self,
        request: Request<pb::EvaluateRequest>,
    ) -> Result<Response<pb::EvaluateResponse>, Status> {
        let span = call_span("evaluate", request.metadata());
        let request = request.into_inner();
        let scene = self.scenes.get(&request.scene_id).ok_or_else(|| {
            Status::failed_precondition(format!(
                "scene_id: scene {:?} is not loaded",
                request.scene_id
            ))
        })?;
        let settings = request
            .inner
            .as_ref()
            .ok_or_else(|| Status::invalid_argument("inner: is missing"))?;
        let inner = wire::inner_config(settings)
            .map_err(|e| Status::invalid_argument(format!("inner.{e}")))?;
        if request.candidates.is_empty() {
            return Err(Status::invalid_argument("candidates: is empty"));
        }
        let work = request
            .candidates
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let invalid = |e: clothfit_proto::ConversionError| {
                    Status::invalid_argument(format!("candidates[{k}].{e}"))
                };
                let work = match &c.step {
                    None => Work::Fit(wire::trial(c, &scene.data.scene).map_err(invalid)?),
                    Some(_) => {
                        let mut step = wire::step_input(c, &scene.data.scene).map_err(invalid)?;
                        // Taken now, so that no eviction can take it away before the step runs.
                        let start = match step.state.take() {
                            Some(state) => {
                                let state = Arc::new(state);
                                self.steps.keep_state(step.state_id.clone(), Arc::clone(&state));
                                state
                            }
                            None => self.steps.state(&step.state_id).ok_or_else(|| {
                                Status::failed_precondition(format!(
                                    "candidates[{k}].step.state_id: state {:?} is not held here; send it",
                                    step.state_id
                                ))
                            })?,
                        };
                        // A held state may be another grid's (a step of a coarse fit names
                        // a state of the scene's grid, say).
                        if start.positions.len() != step.particles {
                            return Err(Status::invalid_argument(format!(
                                "candidates[{k}].step.state_id: state {:?} has {} particles, the step's cloth {}",
                                step.state_id,
                                start.positions.len(),
                                step.particles
                            )));
                        }
                        Work::Step(step, start)
                    }
                };
                Ok::<_, Status>((c.id, work))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let cancel = Arc::new(AtomicBool::new(false));
        let _stop = CancelOnDrop(Arc::clone(&cancel));
        let runs = work.into_iter().map(|(id, work)| {
            let (scene, inner, cancel, slots, steps) = (
                Arc::clone(&scene),
                inner.clone(),
                Arc::clone(&cancel),
                Arc::clone(&self.slots),
                Arc::clone(&self.steps),
            );
            let scene_id = request.scene_id.clone();
            let span = span.clone();
            async move {
                let _slot = slots
                    .acquire_owned()
                    .await
                    .map_err(|_| Status::unavailable("the worker is shutting down"))?;
                let started = std::time::Instant::now();
                let current = Span::current();
                let mut result = tokio::task::spawn_blocking(move || {
                    let _span = current.entered();
                    match work {
                        Work::Fit(trial) => fit(&scene, &trial, &inner, &cancel, id),
                        Work::Step(step, start) => {
                            step_here(&steps, &scene_id, &scene, &step, &start, id)
                        }
                    }
                })
                .await
                .unwrap_or_else(|e| {
                    let failed = TrialOutcome::failed(format!("the evaluation panicked: {e}"));
                    wire::candidate_result(id, &failed)
                });
                debug!(candidate = id, error = result.total_error, "evaluated");
                result.seconds = started.elapsed().as_secs_f64();
                Ok::<_, Status>(result)
            }
            .instrument(span)
        });
        let results = futures::future::join_all(runs)
            .await
            .into_iter()
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Response::new(pb::EvaluateResponse { results }))
    }
}

/// One candidate's work: a whole inner fit, or one frame step of a fit the coordinator runs.
enum Work {
    Fit(Trial),
    Step(wire::StepInput, Arc<ClothState>),
}

fn fit(
    scene: &LoadedScene,
    trial: &Trial,
    inner: &clothfit_coordinator::fit::InnerConfig,
    cancel: &AtomicBool,
    id: u64,
) -> pb::CandidateResult {
    let fit = fit_frames(
        &scene.data.scene,
        &scene.observations,
        trial,
        inner,
        None,
        cancel,
    );
    wire::candidate_result(id, &TrialOutcome::from(fit))
}

/// Runs a frame step from `start`; keeps the reached state, when asked to, for the steps that
/// follow.
fn step_here(
    cache: &StepCache,
    scene_id: &str,
    scene: &LoadedScene,
    step: &wire::StepInput,
    start: &ClothState,
    id: u64,
) -> pb::CandidateResult {
    let (key, mut evaluator) = cache.evaluator(scene_id, scene, step);
    let value = run_step(
        &mut evaluator,
        step.frame,
        start,
        &step.targets,
        step.lookahead.as_deref(),
        step.lookahead_bound,
        step.keep_state,
    );
    cache.put_back(key, evaluator);
    // The kept state's wire form gives its id and its answer, made once.
    let value = value.map(|mut v| {
        let kept = v.reached.take().map(|reached| {
            let wire = pb::ClothState::from(&reached);
            let id = clothfit_proto::content_id(&wire);
            cache.keep_state(id.clone(), Arc::new(reached));
            (id, wire)
        });
        (v, kept)
    });
    wire::step_result(id, value)
}

/// Serves `service` on `listener`, registered with `coordinator` (advertised as `advertise`)
/// when given, until `shutdown`; in-flight calls finish first.
pub async fn serve(
    service: WorkerService,
    listener: TcpListener,
    coordinator: Option<(String, String)>,
    shutdown: impl std::future::Future<Output = ()> + Send,
) -> Result<(), tonic::transport::Error> {
    let limit = service.options.max_message_bytes;
    let threads = service.options.threads as u32;
    let security = service.options.server_security.clone();
    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<WorkerServer<WorkerService>>().await;
    // Health needs no token, so probes need no secret; everything else goes through `guard`.
    let mut server = security
        .apply(tonic::transport::Server::builder())?
        .add_service(health_service);
    if let Ok(reflection) = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
        .build_v1()
    {
        server = server.add_service(security.guard(reflection));
    }
    let registration = coordinator.map(|(coordinator, advertise)| {
        let name = hostname();
        tokio::spawn(crate::keep_registered(
            coordinator,
            advertise,
            threads,
            name,
            service.options.coordinator_security.clone(),
        ))
    });
    info!(
        addr = ?listener.local_addr().ok(),
        threads,
        tls = security.is_tls(),
        token = security.has_token(),
        "worker listening"
    );
    let served = server
        .add_service(
            security.guard(
                WorkerServer::new(service)
                    .max_decoding_message_size(limit)
                    .max_encoding_message_size(limit),
            ),
        )
        .serve_with_incoming_shutdown(clothfit_proto::nodelay_incoming(listener), shutdown)
        .await;
    if let Some(r) = registration {
        r.abort();
    }
    served
}

fn hostname() -> String {
    std::fs::read_to_string(Path::new("/etc/hostname"))
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "worker".into())
}
