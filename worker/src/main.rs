//! `clothfit-worker`: a worker process for a clothfit coordinator.

use clap::Parser;

fn main() -> anyhow::Result<()> {
    let command = clothfit_worker::cli::WorkerCommand::parse();
    clothfit_worker::cli::init_logging(command.log_format, "info");
    clothfit_worker::cli::run(command.args)
}
