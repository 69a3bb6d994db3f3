//! `clothfit-coordinator`: the coordinator service alone. It links none of the `clothfit`
//! front end's plotting or tracking (OpenCV), so its container image needs nothing beside it.

use std::process::ExitCode;

use clap::Parser;
use clothfit_coordinator::cli::{self, CoordinatorCommand, CoordinatorSubcommand};
use clothfit_proto::{health, logging};

fn main() -> ExitCode {
    let command = CoordinatorCommand::parse();
    let outcome = match command.command {
        Some(CoordinatorSubcommand::Health(args)) => {
            health::run(&args, cli::DEFAULT_COORDINATOR_URL).map_err(anyhow::Error::from)
        }
        None => {
            logging::init_logging(command.log_format, "info");
            cli::run(&command.args)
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
