//! One module per subcommand, each with a `run`.

pub mod bench;
pub mod fit;
pub mod simulate;
pub mod synth;
