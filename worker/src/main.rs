//! `clothfit-worker`: a worker process for a clothfit coordinator.

use std::process::ExitCode;

use clap::Parser;
use clothfit_proto::{health, logging};
use clothfit_worker::cli::{self, WorkerCommand, WorkerSubcommand, DEFAULT_WORKER_URL};

fn main() -> ExitCode {
    let command = WorkerCommand::parse();
    let outcome = match command.command {
        Some(WorkerSubcommand::Health(args)) => {
            health::run(&args, DEFAULT_WORKER_URL).map_err(anyhow::Error::from)
        }
        None => {
            logging::init_logging(command.log_format, "info");
            cli::run(command.args)
        }
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
