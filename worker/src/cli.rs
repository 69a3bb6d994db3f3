//! The worker's command line, shared by `clothfit-worker` and `clothfit worker`.

use std::net::SocketAddr;

use anyhow::Context;
use clap::{Args, ValueEnum};
use tracing::info;

use crate::{serve, WorkerOptions, WorkerService};

/// Runs a worker: evaluates candidate fabrics for a coordinator.
#[derive(Args, Debug, Clone)]
#[command(about = "Run a worker that evaluates candidate fabrics for a coordinator")]
pub struct WorkerArgs {
    /// Address to serve the Worker API on (port 0 picks a free port).
    #[arg(long, default_value = "127.0.0.1:50061")]
    pub listen: SocketAddr,
    /// The coordinator to register with, e.g. http://127.0.0.1:50051.
    #[arg(long)]
    pub coordinator: Option<String>,
    /// The URL the coordinator reaches this worker at (default: http://<listen address>).
    #[arg(long)]
    pub advertise: Option<String>,
    /// Candidates evaluated at once (default: the machine's cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Bound on the memory of cached scenes, MiB.
    #[arg(long, default_value_t = 1024)]
    pub max_cache_mib: usize,
    /// Largest gRPC message accepted or sent, MiB.
    #[arg(long, default_value_t = 256)]
    pub max_message_mib: usize,
}

/// `clothfit-worker`'s own argument parser.
#[derive(clap::Parser, Debug)]
#[command(name = "clothfit-worker", version)]
pub struct WorkerCommand {
    #[command(flatten)]
    pub args: WorkerArgs,
    /// Log format on stderr (levels via RUST_LOG, default info).
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
}

/// How log lines are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// One human-readable line per event, with its spans' fields.
    Text,
    /// One JSON object per line, with the event's spans and their fields (`job`, `worker`).
    Json,
}

/// Logs to stderr in `format`, filtered by `RUST_LOG` (default `default_filter`).
pub fn init_logging(format: LogFormat, default_filter: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
}

/// Runs the worker until SIGTERM or Ctrl-C; work in flight finishes first.
pub fn run(args: WorkerArgs) -> anyhow::Result<()> {
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .worker_threads(2)
        .max_blocking_threads(threads + 4)
        .build()
        .context("starting the runtime")?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(args.listen)
            .await
            .with_context(|| format!("--listen {}: cannot bind", args.listen))?;
        let addr = listener.local_addr().context("reading the bound address")?;
        // Tests and launchers read the chosen port from this line.
        println!("listening on {addr}");
        let advertise = args.advertise.unwrap_or_else(|| format!("http://{addr}"));
        let service = WorkerService::new(WorkerOptions {
            threads,
            max_cache_bytes: args.max_cache_mib << 20,
            max_message_bytes: args.max_message_mib << 20,
        });
        serve(
            service,
            listener,
            args.coordinator.map(|c| (c, advertise)),
            shutdown_signal(),
        )
        .await
        .context("serving")?;
        info!("worker stopped");
        Ok(())
    })
}

/// Resolves on SIGTERM or Ctrl-C.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = term => {},
    }
    info!("shutting down: finishing work in flight");
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[test]
    fn log_format_defaults_to_text_and_takes_json() {
        let parse = |args: &[&str]| {
            WorkerCommand::try_parse_from(
                std::iter::once("clothfit-worker").chain(args.iter().copied()),
            )
        };
        assert_eq!(parse(&[]).expect("parses").log_format, LogFormat::Text);
        let json = parse(&["--log-format", "json"]).expect("parses");
        assert_eq!(json.log_format, LogFormat::Json);
        assert!(parse(&["--log-format", "xml"]).is_err());
    }
}
