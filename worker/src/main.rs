//! `clothfit-worker`: a worker process for a clothfit coordinator.

use clap::Parser;

fn main() -> anyhow::Result<()> {
    let args = clothfit_worker::cli::WorkerCommand::parse().args;
    clothfit_worker::cli::init_logging();
    clothfit_worker::cli::run(args)
}
