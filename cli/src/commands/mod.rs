//! One module per subcommand, each with a `run`.

pub mod bench;
pub mod bench_attractors;
pub mod bench_load;
pub mod bench_sensitivity;
pub mod bench_service;
pub mod demo;
pub mod fit;
pub mod masks;
pub mod service;
pub mod simulate;
pub mod synth;
pub mod track;
