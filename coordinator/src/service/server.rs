//! The `Coordinator` gRPC service and the server around it (health, reflection, size limits).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::Arc;

use clothfit_proto::coordinator_server::{Coordinator, CoordinatorServer};
use clothfit_proto::security::ServerSecurity;
use clothfit_proto::{self as pb};
use tokio::net::TcpListener;
use tokio_stream::Stream;
use tonic::{Request, Response, Status};
use tracing::info;

use super::dispatch::{DispatchConfig, Dispatcher};
use super::jobs::{is_finished, Jobs, SceneCache};
use super::limits::Limits;
use super::store::{Store, StoreError};

/// How to run a coordinator.
#[derive(Clone, Debug, Default)]
pub struct CoordinatorOptions {
    /// The store's directory; `None` keeps everything in memory (nothing survives a restart).
    pub data: Option<PathBuf>,
    pub dispatch: DispatchConfig,
    /// TLS and the token required of callers (clients and workers).
    pub security: ServerSecurity,
    pub limits: Limits,
}

/// The coordinator's service state.
#[derive(Clone)]
pub struct CoordinatorService {
    jobs: Arc<Jobs>,
    pool: Dispatcher,
    security: ServerSecurity,
}

impl CoordinatorService {
    /// Opens the store, starts the worker pool and resumes unfinished jobs. Must run inside a
    /// tokio runtime.
    pub fn start(options: &CoordinatorOptions) -> Result<CoordinatorService, StartError> {
        let store = Arc::new(match &options.data {
            Some(dir) => {
                std::fs::create_dir_all(dir).map_err(|source| StartError::DataDir {
                    path: dir.clone(),
                    source,
                })?;
                Store::open(&dir.join("coordinator.redb"))?
            }
            None => Store::in_memory()?,
        });
        let scenes = Arc::new(SceneCache::default());
        let lookup = {
            let (store, scenes) = (Arc::clone(&store), Arc::clone(&scenes));
            Arc::new(move |id: &str| scenes.get(&store, id))
        };
        let pool = Dispatcher::new(options.dispatch.clone(), lookup);
        let jobs = Jobs::new(store, pool.clone(), scenes, options.limits);
        let resumed = jobs.resume_all()?;
        if resumed > 0 {
            info!(resumed, "resumed unfinished jobs");
        }
        Ok(CoordinatorService {
            jobs,
            pool,
            security: options.security.clone(),
        })
    }

    pub fn pool(&self) -> &Dispatcher {
        &self.pool
    }

    pub fn jobs(&self) -> &Arc<Jobs> {
        &self.jobs
    }

    /// Serves the coordinator, with health and reflection, on `listener` until `shutdown`.
    pub async fn serve(
        self,
        listener: TcpListener,
        shutdown: impl std::future::Future<Output = ()> + Send,
    ) -> Result<(), tonic::transport::Error> {
        let limit = self.pool.config().max_message_bytes;
        let (health, health_service) = tonic_health::server::health_reporter();
        health
            .set_serving::<CoordinatorServer<CoordinatorService>>()
            .await;
        let reflection = tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
            .build_v1();
        let addr: Option<SocketAddr> = listener.local_addr().ok();
        let security = self.security.clone();
        info!(
            ?addr,
            tls = security.is_tls(),
            token = security.has_token(),
            "coordinator listening"
        );
        let service = security.guard(
            CoordinatorServer::new(self)
                .max_decoding_message_size(limit)
                .max_encoding_message_size(limit),
        );
        // Health needs no token, so probes need no secret; everything else goes through `guard`.
        let mut server = security
            .apply(tonic::transport::Server::builder())?
            .add_service(health_service);
        if let Ok(reflection) = reflection {
            server = server.add_service(security.guard(reflection));
        }
        server
            .add_service(service)
            .serve_with_incoming_shutdown(clothfit_proto::nodelay_incoming(listener), shutdown)
            .await
    }
}

/// Why a coordinator could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error("{}: cannot create the data directory: {source}", path.display())]
    DataDir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Store(#[from] StoreError),
}

type EventStream = Pin<Box<dyn Stream<Item = Result<pb::JobEvent, Status>> + Send>>;

fn job_id(id: &str) -> Result<&str, Status> {
    if id.is_empty() {
        Err(Status::invalid_argument("job_id: is empty"))
    } else {
        Ok(id)
    }
}

#[tonic::async_trait]
impl Coordinator for CoordinatorService {
    async fn submit_job(
        &self,
        request: Request<pb::SubmitJobRequest>,
    ) -> Result<Response<pb::SubmitJobResponse>, Status> {
        let job_id = self.jobs.submit(request.into_inner()).await?;
        Ok(Response::new(pb::SubmitJobResponse { job_id }))
    }

    async fn get_job(
        &self,
        request: Request<pb::GetJobRequest>,
    ) -> Result<Response<pb::Job>, Status> {
        let id = request.into_inner().job_id;
        Ok(Response::new(self.jobs.get(job_id(&id)?)?))
    }

    type WatchJobStream = EventStream;

    async fn watch_job(
        &self,
        request: Request<pb::WatchJobRequest>,
    ) -> Result<Response<Self::WatchJobStream>, Status> {
        let id = request.into_inner().job_id;
        let stream: EventStream = match self.jobs.watch(job_id(&id)?)? {
            Err(finished) => Box::pin(tokio_stream::once(Ok(pb::JobEvent {
                job: Some(finished),
            }))),
            Ok(receiver) => Box::pin(futures::stream::unfold(
                Some((receiver, true)),
                |state| async move {
                    let (mut receiver, first) = state?;
                    // An unseen final value is still delivered after the job's sender is gone.
                    if !first && receiver.changed().await.is_err() {
                        return None;
                    }
                    let job = receiver.borrow_and_update().clone();
                    let next = (!is_finished(job.state)).then_some((receiver, false));
                    Some((Ok(pb::JobEvent { job: Some(job) }), next))
                },
            )),
        };
        Ok(Response::new(stream))
    }

    async fn get_result(
        &self,
        request: Request<pb::GetResultRequest>,
    ) -> Result<Response<pb::JobResult>, Status> {
        let id = request.into_inner().job_id;
        let jobs = Arc::clone(&self.jobs);
        let id = job_id(&id)?.to_string();
        let result = tokio::task::spawn_blocking(move || jobs.result(&id))
            .await
            .map_err(|e| Status::internal(e.to_string()))??;
        Ok(Response::new(result))
    }

    async fn cancel_job(
        &self,
        request: Request<pb::CancelJobRequest>,
    ) -> Result<Response<pb::Job>, Status> {
        let id = request.into_inner().job_id;
        Ok(Response::new(self.jobs.cancel(job_id(&id)?)?))
    }

    async fn list_jobs(
        &self,
        _request: Request<pb::ListJobsRequest>,
    ) -> Result<Response<pb::ListJobsResponse>, Status> {
        Ok(Response::new(pb::ListJobsResponse {
            jobs: self.jobs.list()?,
        }))
    }

    async fn register_worker(
        &self,
        request: Request<pb::RegisterWorkerRequest>,
    ) -> Result<Response<pb::RegisterWorkerResponse>, Status> {
        let r = request.into_inner();
        if r.threads == 0 {
            return Err(Status::invalid_argument("threads: must be >= 1"));
        }
        let worker_id = self
            .pool
            .register(&r.url, &r.name, r.threads as usize)
            .map_err(|e| Status::invalid_argument(format!("url: {e}")))?;
        Ok(Response::new(pb::RegisterWorkerResponse {
            worker_id,
            heartbeat_interval_ms: self.pool.config().heartbeat_interval.as_millis() as u32,
        }))
    }

    async fn heartbeat(
        &self,
        request: Request<pb::HeartbeatRequest>,
    ) -> Result<Response<pb::HeartbeatResponse>, Status> {
        let known = self.pool.heartbeat(&request.into_inner().worker_id);
        Ok(Response::new(pb::HeartbeatResponse { known }))
    }
}
