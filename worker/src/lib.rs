//! `clothfit-worker`: evaluates candidate fabrics of loaded scenes for a coordinator, on its
//! own threads, and keeps itself registered with that coordinator.
//!
//! - [`WorkerService`]: the `Worker` gRPC service (scene cache, batched evaluations, frame
//!   steps from start states it keeps).
//! - [`keep_registered`]: registration and heartbeats, retried with backoff while the
//!   coordinator is away.
//! - [`serve`]: both, with health and reflection, until a shutdown signal; in-flight
//!   evaluations finish before it returns.
//! - [`cli`]: the worker's command line, for `clothfit-worker` and `clothfit worker`.
//!
//! The security flags, the health probe, logging and the shutdown signal it shares with the
//! coordinator are in `clothfit_proto`.

pub mod cli;
mod registration;
mod scene_cache;
mod service;
mod step_cache;

pub use registration::keep_registered;
pub use scene_cache::SceneCache;
pub use service::{serve, WorkerOptions, WorkerService};
