//! `clothfit`: the command-line front end. Parses flags, sets up logging, runs a subcommand and
//! turns its error into a message and an exit code.

mod accuracy;
mod args;
mod commands;
mod fabric_spec;
mod output;
mod plots;
mod run_writer;
mod scene_input;

use std::process::ExitCode;

use args::{BenchCommand, Cli, Command, LogFormat};
use clap::Parser;

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Commands that run the service inside this process keep its routine messages out of
    // the way of their own output.
    let embedded = matches!(
        cli.command,
        Command::Fit(_) | Command::Bench(BenchCommand::Service(_))
    );
    init_logging(cli.log_format, embedded);
    let outcome = match &cli.command {
        Command::Synth(a) => commands::synth::run(a),
        Command::Simulate(a) => commands::simulate::run(a),
        Command::Fit(a) => commands::fit::run(a),
        Command::Bench(BenchCommand::Fit(a)) => commands::bench::run_fit(a),
        Command::Bench(BenchCommand::Service(a)) => commands::bench_service::run(a),
        Command::Bench(BenchCommand::Load(a)) => commands::bench_load::run(a),
        Command::Bench(BenchCommand::Attractors(a)) => commands::bench_attractors::run(a),
        Command::Bench(BenchCommand::Sensitivity(a)) => commands::bench_sensitivity::run(a),
        Command::Coordinator(a) => clothfit_coordinator::cli::run(a),
        Command::Worker(a) => clothfit_worker::cli::run(a.clone()),
        Command::Submit(a) => commands::service::submit(a),
        Command::Watch(a) => commands::service::watch(a),
        Command::Result(a) => commands::service::result(a),
        Command::Jobs(a) => commands::service::jobs(a),
        Command::Cancel(a) => commands::service::cancel(a),
        Command::Demo(a) => commands::demo::run(a),
        Command::Health(a) => clothfit_proto::health::run(a, args::DEFAULT_COORDINATOR_URL)
            .map_err(anyhow::Error::from),
        Command::Track(a) => commands::track::run(a),
        Command::Masks(a) => commands::masks::run(a),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

fn init_logging(format: LogFormat, embedded_service: bool) {
    let default = if embedded_service {
        "info,clothfit_worker=warn,clothfit_coordinator::service=warn"
    } else {
        "info"
    };
    clothfit_proto::logging::init_logging(format, default);
}
