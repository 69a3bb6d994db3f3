//! One module per subcommand, each with a `run`.

pub mod fit;
pub mod simulate;
pub mod synth;
