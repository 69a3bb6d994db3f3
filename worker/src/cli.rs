//! The worker's command line, shared by `clothfit-worker` and `clothfit worker`.

use std::net::SocketAddr;

use anyhow::Context;
use clap::{Args, Subcommand};
use clothfit_proto::health::HealthArgs;
use clothfit_proto::logging::LogFormat;
use clothfit_proto::security_args::ServiceSecurityArgs;
use clothfit_proto::shutdown::shutdown_signal;
use tracing::info;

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
    /// Bound on the memory of cached scenes, MiB; the start states of frame steps get a
    /// quarter of it again.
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
