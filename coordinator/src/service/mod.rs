//! The coordinator as a gRPC service: jobs in an embedded store, and a pool of remote workers
//! that evaluate the fits' trials.

mod dispatch;
mod jobs;
mod limits;
mod metrics;
mod remote_trials;
mod server;
mod store;
pub mod wire;

pub use dispatch::{
    DispatchConfig, DispatchStats, Dispatcher, WorkerInfo, JOB_HEADER, WORKER_HEADER,
};
pub use jobs::{
    check_options, decode_scene, fit_config, fit_outcome, fit_result, is_finished, state_name, Jobs,
};
pub use limits::{scene_bytes, Limits};
pub use metrics::{serve_metrics, DispatchMetrics, Metrics, Outcome};
pub use server::{CoordinatorOptions, CoordinatorService, StartError};
pub use store::{Store, StoreError};
