//! `clothfit-proto`: the gRPC API of the clothfit coordinator and workers (`clothfit.v1`),
//! generated from `proto/clothfit.proto`, and the conversions between its messages and the
//! core's types, and the transport security ([`security`]) both services and their clients
//! share.
//!
//! The command-line pieces every service binary shares live here too, as the one crate they
//! all depend on: the security flags ([`security_args`]), the health probe ([`health`]), the
//! log set-up ([`logging`]) and the shutdown signal ([`shutdown`]).

mod convert;
pub mod health;
mod incoming;
pub mod logging;
mod scene_bundle;
pub mod security;
pub mod security_args;
pub mod shutdown;

#[allow(clippy::all, clippy::pedantic, missing_docs)]
mod generated {
    tonic::include_proto!("clothfit.v1");
}

pub use convert::{content_id, finite, frames_of, required, ConversionError};
pub use generated::*;
pub use incoming::nodelay_incoming;
pub use scene_bundle::{bundle_files, bundle_from_dir, bundle_from_prepared, scene_id};

/// The encoded file-descriptor set of the API, for `tonic-reflection`.
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/clothfit_descriptor.bin"));
