//! `clothfit-worker`: evaluates candidate fabrics of loaded scenes for a coordinator, on its
//! own threads, and keeps itself registered with that coordinator.
//!
//! - [`WorkerService`]: the `Worker` gRPC service (scene cache, batched evaluations).
//! - [`keep_registered`]: registration and heartbeats, retried with backoff while the
//!   coordinator is away.
//! - [`serve`]: both, with health and reflection, until a shutdown signal; in-flight
//!   evaluations finish before it returns.
//! - [`security_args`]: the TLS and token flags, shared with the coordinator and the client
//!   commands.
//! - [`health::check`]: the client side of the health service, for container probes.

pub mod cli;
pub mod health;
mod registration;
mod scene_cache;
pub mod security_args;
mod service;

pub use registration::keep_registered;
pub use scene_cache::SceneCache;
pub use service::{serve, WorkerOptions, WorkerService};
