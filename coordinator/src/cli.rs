//! The coordinator's command line, shared by `clothfit-coordinator` and
//! `clothfit coordinator`.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::{Args, Subcommand};
use clothfit_proto::health::HealthArgs;
use clothfit_proto::logging::LogFormat;
use clothfit_proto::security_args::ServiceSecurityArgs;
use clothfit_proto::shutdown::shutdown_signal;
use tracing::warn;

use crate::service::{
    serve_metrics, CoordinatorOptions, CoordinatorService, DispatchConfig, Limits,
};

/// Where `health` looks by default: a coordinator on its default port.
pub const DEFAULT_COORDINATOR_URL: &str = "http://127.0.0.1:50051";

/// Runs the coordinator service: fitting jobs, their store and the worker pool.
#[derive(Args, Debug, Clone)]
pub struct CoordinatorArgs {
    /// Address to serve on (port 0 picks a free port).
    #[arg(long, default_value = "127.0.0.1:50051")]
    pub listen: SocketAddr,
    /// Directory of the job store; jobs survive restarts through it.
    // Required, but an Option so that `clothfit-coordinator health` parses without it.
    #[arg(long, required = true)]
    pub data: Option<PathBuf>,
    /// How often workers heartbeat, ms.
    #[arg(long, default_value_t = 1000)]
    pub heartbeat_ms: u64,
    /// Drop a worker silent this long, ms, and move its work.
    #[arg(long, default_value_t = 5000)]
    pub worker_timeout_ms: u64,
    /// Longest one evaluation may take on a worker before it moves to another, s.
    #[arg(long, default_value_t = 900.0)]
    pub eval_deadline_s: f64,
    /// Frame steps sent to a worker beyond its threads, to wait in its own queue so that no
    /// thread idles for a round trip (0: only to free threads).
    #[arg(long, default_value_t = 1)]
    pub queued_steps: usize,
    /// Largest gRPC message accepted or sent, MiB (a submitted scene travels in one).
    #[arg(long, default_value_t = 256)]
    pub max_message_mib: usize,
    /// TLS for this server (--tls-cert, --tls-key, --tls-client-ca), for reaching the workers
    /// (--tls-ca, --tls-client-cert, --tls-client-key), and the cluster token.
    #[command(flatten)]
    pub security: ServiceSecurityArgs,
    /// Largest submitted scene (silhouettes + files + scene.toml), MiB; at most
    /// --max-message-mib. Bigger scenes are refused with ResourceExhausted.
    #[arg(long, default_value_t = 128, value_parser = clap::value_parser!(u64).range(1..))]
    pub max_scene_mib: u64,
    /// Most unfinished jobs at once; further submissions are refused with ResourceExhausted.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_jobs: u32,
    /// Most candidates one job keeps queued for the workers; the job waits for room beyond.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_queued: u32,
    /// Serve Prometheus metrics at http://ADDR/metrics (port 0 picks a free port).
    #[arg(long)]
    pub metrics_listen: Option<SocketAddr>,
}

/// `clothfit-coordinator`'s own argument parser: the coordinator's flags, or a subcommand.
#[derive(clap::Parser, Debug)]
#[command(
    name = "clothfit-coordinator",
    version,
    about = "Run the clothfit coordinator: fitting jobs, their store and the worker pool",
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
pub struct CoordinatorCommand {
    #[command(subcommand)]
    pub command: Option<CoordinatorSubcommand>,
    #[command(flatten)]
    pub args: CoordinatorArgs,
    /// Log format on stderr (levels via RUST_LOG, default info).
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
}

#[derive(Subcommand, Debug)]
pub enum CoordinatorSubcommand {
    /// Check that a coordinator (default: this host's, on port 50051) is serving.
    Health(HealthArgs),
}

impl CoordinatorArgs {
    /// The service's settings, checked: what clap cannot check alone fails here.
    pub fn options(&self) -> anyhow::Result<CoordinatorOptions> {
        let data = self.data.clone().context("--data is required")?;
        anyhow::ensure!(
            self.eval_deadline_s.is_finite() && self.eval_deadline_s > 0.0,
            "--eval-deadline-s must be a positive number of seconds"
        );
        // A scene travels in one message: a bigger scene limit could never be reached.
        anyhow::ensure!(
            self.max_scene_mib <= self.max_message_mib as u64,
            "--max-scene-mib {} is over --max-message-mib {}: raise the message limit too",
            self.max_scene_mib,
            self.max_message_mib
        );
        Ok(CoordinatorOptions {
            data: Some(data),
            dispatch: DispatchConfig {
                heartbeat_interval: Duration::from_millis(self.heartbeat_ms.max(10)),
                worker_timeout: Duration::from_millis(self.worker_timeout_ms.max(20)),
                eval_deadline: Duration::from_secs_f64(self.eval_deadline_s),
                max_message_bytes: self.max_message_mib << 20,
                worker_security: self.security.client()?,
                queued_steps: self.queued_steps,
            },
            security: self.security.server()?,
            limits: Limits {
                max_scene_bytes: self.max_scene_mib << 20,
                max_jobs: self.max_jobs as usize,
                max_queued: self.max_queued as usize,
            },
        })
    }
}

/// Runs the coordinator until SIGTERM or Ctrl-C.
pub fn run(args: &CoordinatorArgs) -> anyhow::Result<()> {
    let options = args.options()?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the runtime")?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(args.listen)
            .await
            .with_context(|| format!("--listen {}: cannot bind", args.listen))?;
        let addr = listener.local_addr()?;
        let service = CoordinatorService::start(&options).context("starting the coordinator")?;
        if let Some(metrics_addr) = args.metrics_listen {
            let metrics = tokio::net::TcpListener::bind(metrics_addr)
                .await
                .with_context(|| format!("--metrics-listen {metrics_addr}: cannot bind"))?;
            // Launchers read the chosen port from this line, as from the one below.
            println!("metrics on {}", metrics.local_addr()?);
            let service = service.clone();
            tokio::spawn(async move {
                // Stops with the runtime, when the coordinator does.
                if let Err(e) = serve_metrics(service, metrics, std::future::pending()).await {
                    warn!("the metrics endpoint stopped: {e}");
                }
            });
        }
        // Launchers read the chosen port from this line.
        println!("listening on {addr}");
        service
            .serve(listener, shutdown_signal())
            .await
            .context("serving")
    })
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    fn parse(args: &[&str]) -> Result<CoordinatorCommand, clap::Error> {
        CoordinatorCommand::try_parse_from(
            std::iter::once("clothfit-coordinator").chain(args.iter().copied()),
        )
    }

    fn coordinator(args: &[&str]) -> CoordinatorArgs {
        let command = parse(args).expect("parses");
        assert!(command.command.is_none());
        command.args
    }

    #[test]
    fn the_coordinator_flags_run_a_coordinator() {
        let c = coordinator(&[
            "--listen",
            "0.0.0.0:50051",
            "--data",
            "/var/lib/clothfit",
            "--heartbeat-ms",
            "250",
            "--worker-timeout-ms",
            "2000",
            "--eval-deadline-s",
            "30",
        ]);
        assert_eq!(c.listen, "0.0.0.0:50051".parse().unwrap());
        assert_eq!(c.data, Some(PathBuf::from("/var/lib/clothfit")));
        assert_eq!((c.heartbeat_ms, c.worker_timeout_ms), (250, 2000));
        assert_eq!((c.eval_deadline_s, c.max_message_mib), (30.0, 256));
        let d = coordinator(&["--data", "d"]);
        assert_eq!(d.listen, "127.0.0.1:50051".parse().unwrap());
        assert!(d.options().is_ok());
        assert!(parse(&[]).is_err(), "--data is required");
    }

    #[test]
    fn limits_and_metrics_flags() {
        let c = coordinator(&["--data", "d"]);
        assert_eq!((c.max_scene_mib, c.max_jobs, c.max_queued), (128, 64, 64));
        assert_eq!(c.metrics_listen, None);
        let c = coordinator(&[
            "--data",
            "d",
            "--max-scene-mib",
            "8",
            "--max-jobs",
            "2",
            "--max-queued",
            "3",
            "--metrics-listen",
            "127.0.0.1:0",
        ]);
        assert_eq!((c.max_scene_mib, c.max_jobs, c.max_queued), (8, 2, 3));
        assert_eq!(c.metrics_listen, Some("127.0.0.1:0".parse().unwrap()));
        for bad in [
            ["--max-jobs", "0"],
            ["--max-queued", "0"],
            ["--max-scene-mib", "0"],
            ["--metrics-listen", "localhost"],
        ] {
            assert!(parse(&["--data", "d", bad[0], bad[1]]).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn settings_clap_cannot_check_are_refused() {
        let deadline = coordinator(&["--data", "d", "--eval-deadline-s", "0"]);
        let e = deadline.options().expect_err("no deadline").to_string();
        assert!(e.contains("--eval-deadline-s"), "{e}");
        let scene = coordinator(&["--data", "d", "--max-scene-mib", "300"]);
        let e = scene.options().expect_err("over the message").to_string();
        assert!(e.contains("--max-message-mib"), "{e}");
    }

    #[test]
    fn health_takes_an_optional_url() {
        let Some(CoordinatorSubcommand::Health(h)) = parse(&["health"]).unwrap().command else {
            panic!("not health")
        };
        assert_eq!((h.url, h.timeout_ms), (None, 3000));
        let command = parse(&["health", "http://coord:50051", "--timeout-ms", "500"]);
        let Some(CoordinatorSubcommand::Health(h)) = command.unwrap().command else {
            panic!("not health")
        };
        assert_eq!(
            (h.url.as_deref(), h.timeout_ms),
            (Some("http://coord:50051"), 500)
        );
    }

    #[test]
    fn coordinator_flags_and_health_do_not_mix() {
        assert!(parse(&["--data", "d", "health"]).is_err());
        assert!(parse(&["health", "--data", "d"]).is_err());
    }

    #[test]
    fn log_format_defaults_to_text_and_takes_json() {
        let text = parse(&["--data", "d"]).expect("parses");
        assert_eq!(text.log_format, LogFormat::Text);
        let json = parse(&["--data", "d", "--log-format", "json"]).expect("parses");
        assert_eq!(json.log_format, LogFormat::Json);
    }
}
