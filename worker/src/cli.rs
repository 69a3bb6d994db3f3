//! The worker's command line, shared by `clothfit-worker` and `clothfit worker`, and the
//! health probe both binaries offer (`clothfit-worker health`, `clothfit health`).

use std::net::SocketAddr;
use std::time::Duration;

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use tracing::info;

use crate::security_args::{ClientSecurityArgs, ServiceSecurityArgs};
use crate::{serve, WorkerOptions, WorkerService};

/// Where `clothfit-worker health` looks by default: a worker on its default port.
pub const DEFAULT_WORKER_URL: &str = "http://127.0.0.1:50061";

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
    /// The URL the coordinator reaches this worker at (default: http://<listen address>, or
    /// https:// with --tls-cert).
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
    /// TLS for this worker's server (--tls-cert, --tls-key, --tls-client-ca), for reaching the
    /// coordinator (--tls-ca, --tls-client-cert, --tls-client-key), and the cluster token.
    #[command(flatten)]
    pub security: ServiceSecurityArgs,
}

/// `clothfit-worker`'s own argument parser: the worker's flags, or a subcommand.
#[derive(clap::Parser, Debug)]
#[command(
    name = "clothfit-worker",
    version,
    args_conflicts_with_subcommands = true
)]
pub struct WorkerCommand {
    #[command(subcommand)]
    pub command: Option<WorkerSubcommand>,
    #[command(flatten)]
    pub args: WorkerArgs,
    /// Log format on stderr (levels via RUST_LOG, default info).
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
}

#[derive(Subcommand, Debug)]
pub enum WorkerSubcommand {
    /// Check that a worker (default: this host's, on port 50061) is serving.
    Health(HealthArgs),
}

/// Checks a server's health through `grpc.health.v1`, for container health checks and
/// orchestrators' probes: exits 0 only when it reports SERVING.
#[derive(Args, Debug, Clone)]
pub struct HealthArgs {
    /// The server's URL, e.g. http://127.0.0.1:50051.
    pub url: Option<String>,
    /// The service to ask about (default: the server as a whole), e.g. clothfit.v1.Worker.
    #[arg(long, default_value = "")]
    pub service: String,
    /// Give up after this long, ms (connecting and the call together).
    #[arg(long, default_value_t = 3000, value_parser = clap::value_parser!(u64).range(1..))]
    pub timeout_ms: u64,
    /// TLS for https:// servers (--tls-ca, and a client certificate for servers that demand
    /// one); the health service needs no token.
    #[command(flatten)]
    pub security: ClientSecurityArgs,
}

/// Runs the health probe against `args.url`, or `default_url` without one; prints the
/// outcome and errors unless the server is serving.
pub fn health(args: &HealthArgs, default_url: &str) -> anyhow::Result<()> {
    let url = args.url.as_deref().unwrap_or(default_url);
    let security = args.security.client()?;
    // One short call: a single-threaded runtime is plenty and starts fastest.
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the runtime")?;
    runtime.block_on(crate::health::check(
        url,
        &args.service,
        Duration::from_millis(args.timeout_ms),
        &security,
    ))?;
    println!("{url}: SERVING");
    Ok(())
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
    let server_security = args.security.server()?;
    let coordinator_security = args.security.client()?;
    if let Some(url) = &args.coordinator {
        // A URL that cannot work fails now, not in the registration loop's retries.
        coordinator_security
            .endpoint(url)
            .context("--coordinator")?;
    }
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
        let scheme = if server_security.is_tls() {
            "https"
        } else {
            "http"
        };
        let advertise = args
            .advertise
            .unwrap_or_else(|| format!("{scheme}://{addr}"));
        let service = WorkerService::new(WorkerOptions {
            threads,
            max_cache_bytes: args.max_cache_mib << 20,
            max_message_bytes: args.max_message_mib << 20,
            server_security,
            coordinator_security,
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

    fn parse(args: &[&str]) -> Result<WorkerCommand, clap::Error> {
        WorkerCommand::try_parse_from(
            std::iter::once("clothfit-worker").chain(args.iter().copied()),
        )
    }

    #[test]
    fn the_worker_flags_run_a_worker() {
        let command = parse(&[
            "--listen",
            "0.0.0.0:50061",
            "--coordinator",
            "http://coord:50051",
            "--advertise",
            "http://w1:50061",
            "--threads",
            "3",
        ])
        .unwrap();
        assert!(command.command.is_none());
        let a = command.args;
        assert_eq!(a.listen, "0.0.0.0:50061".parse().unwrap());
        assert_eq!(a.coordinator.as_deref(), Some("http://coord:50051"));
        assert_eq!(a.advertise.as_deref(), Some("http://w1:50061"));
        assert_eq!((a.threads, a.max_cache_mib), (Some(3), 1024));
        let defaults = parse(&[]).unwrap();
        assert!(defaults.command.is_none());
        assert_eq!(defaults.args.listen, "127.0.0.1:50061".parse().unwrap());
    }

    #[test]
    fn health_takes_an_optional_url() {
        let Some(WorkerSubcommand::Health(h)) = parse(&["health"]).unwrap().command else {
            panic!("not health")
        };
        assert_eq!((h.url, h.service.as_str(), h.timeout_ms), (None, "", 3000));
        let command = parse(&[
            "health",
            "http://w1:50061",
            "--service",
            "clothfit.v1.Worker",
            "--timeout-ms",
            "500",
        ]);
        let Some(WorkerSubcommand::Health(h)) = command.unwrap().command else {
            panic!("not health")
        };
        assert_eq!(h.url.as_deref(), Some("http://w1:50061"));
        assert_eq!(
            (h.service.as_str(), h.timeout_ms),
            ("clothfit.v1.Worker", 500)
        );
        assert!(parse(&["health", "--timeout-ms", "0"]).is_err());
    }

    #[test]
    fn worker_flags_and_health_do_not_mix() {
        assert!(parse(&["--listen", "127.0.0.1:0", "health"]).is_err());
        assert!(parse(&["health", "--listen", "127.0.0.1:0"]).is_err());
    }

    #[test]
    fn log_format_defaults_to_text_and_takes_json() {
        assert_eq!(parse(&[]).expect("parses").log_format, LogFormat::Text);
        let json = parse(&["--log-format", "json"]).expect("parses");
        assert_eq!(json.log_format, LogFormat::Json);
        assert!(parse(&["--log-format", "xml"]).is_err());
    }
}
