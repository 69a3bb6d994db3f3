//! `clothfit-proto`: the gRPC API of the clothfit coordinator and workers (`clothfit.v1`),
//! generated from `proto/clothfit.proto`, and the conversions between its messages and the
//! core's types, and the transport security ([`security`]) both services and their clients
//! share.

mod convert;
mod scene_bundle;
pub mod security;

#[allow(clippy::all, clippy::pedantic, missing_docs)]
mod generated {
    tonic::include_proto!("clothfit.v1");
}

pub use convert::{finite, frames_of, required, ConversionError};
pub use generated::*;
pub use scene_bundle::{bundle_files, bundle_from_dir, bundle_from_prepared, scene_id};

/// The encoded file-descriptor set of the API, for `tonic-reflection`.
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/clothfit_descriptor.bin"));
