//! A health probe for containers and orchestrators: one `grpc.health.v1.Health/Check` call
//! with a deadline, so `HEALTHCHECK` needs no separate `grpc_health_probe` binary. The
//! `health` subcommand of every service binary is [`HealthArgs`] and [`run`].

use std::time::Duration;

use clap::Args;

use crate::security::{ClientSecurity, SecurityError};
use crate::security_args::ClientSecurityArgs;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::HealthCheckRequest;

/// Why a server is not reported healthy.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HealthError {
    /// The URL or the TLS and token flags cannot be used.
    #[error(transparent)]
    Security(#[from] SecurityError),
    #[error("starting the runtime")]
    Runtime(#[source] std::io::Error),
    #[error("cannot reach {url}")]
    Unreachable {
        url: String,
        source: tonic::transport::Error,
    },
    #[error("{url} did not answer within {} ms", timeout.as_millis())]
    TimedOut { url: String, timeout: Duration },
    #[error("{url}: health check failed: {code:?}: {message}")]
    Failed {
        url: String,
        code: tonic::Code,
        message: String,
    },
    #[error("{url}: {} is {}", service_name(service), status.as_str_name())]
    NotServing {
        url: String,
        service: String,
        status: ServingStatus,
    },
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
pub fn run(args: &HealthArgs, default_url: &str) -> Result<(), HealthError> {
    let url = args.url.as_deref().unwrap_or(default_url);
    let security = args.security.client()?;
    // One short call: a single-threaded runtime is plenty and starts fastest.
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(HealthError::Runtime)?;
    runtime.block_on(check(
        url,
        &args.service,
        Duration::from_millis(args.timeout_ms),
        &security,
    ))?;
    println!("{url}: SERVING");
    Ok(())
}

fn service_name(service: &str) -> String {
    if service.is_empty() {
        "the server".into()
    } else {
        format!("service {service:?}")
    }
}

/// Asks the server at `url` whether `service` (`""`: the server as a whole) is serving;
/// `Ok` only for `SERVING`. Connecting and the call together take at most `timeout`.
/// `security` gives TLS (and a client certificate) for `https://` servers; health needs no
/// token.
pub async fn check(
    url: &str,
    service: &str,
    timeout: Duration,
    security: &ClientSecurity,
) -> Result<(), HealthError> {
    let endpoint = security.endpoint(url)?;
    // One deadline over connecting and the call, so a server that accepts connections and
    // never answers counts as timed out.
    let call = async {
        let channel = endpoint
            .connect()
            .await
            .map_err(|source| HealthError::Unreachable {
                url: url.to_string(),
                source,
            })?;
        HealthClient::new(channel)
            .check(HealthCheckRequest {
                service: service.to_string(),
            })
            .await
            .map(tonic::Response::into_inner)
            .map_err(|status| HealthError::Failed {
                url: url.to_string(),
                code: status.code(),
                message: status.message().to_string(),
            })
    };
    let timed_out = || HealthError::TimedOut {
        url: url.to_string(),
        timeout,
    };
    let response = tokio::time::timeout(timeout, call)
        .await
        .map_err(|_| timed_out())??;
    match ServingStatus::try_from(response.status) {
        Ok(ServingStatus::Serving) => Ok(()),
        status => Err(HealthError::NotServing {
            url: url.to_string(),
            service: service.to_string(),
            status: status.unwrap_or(ServingStatus::Unknown),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use tokio::net::TcpListener;
    use tokio_stream::wrappers::TcpListenerStream;

    const TIMEOUT: Duration = Duration::from_secs(5);

    /// A server with only the health service, reporting `clothfit.test.Up` as serving and
    /// `clothfit.test.Down` as not; returns its URL.
    async fn health_server() -> String {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let url = format!("http://{}", listener.local_addr().expect("address"));
        let (reporter, service) = tonic_health::server::health_reporter();
        reporter
            .set_service_status("clothfit.test.Up", tonic_health::ServingStatus::Serving)
            .await;
        reporter
            .set_service_status(
                "clothfit.test.Down",
                tonic_health::ServingStatus::NotServing,
            )
            .await;
        tokio::spawn(async move {
            // The reporter must live as long as the server, or statuses are lost.
            let _reporter = reporter;
            let _ = tonic::transport::Server::builder()
                .add_service(service)
                .serve_with_incoming(TcpListenerStream::new(listener))
                .await;
        });
        url
    }

    #[tokio::test]
    async fn serving_is_healthy() {
        let url = health_server().await;
        check(&url, "", TIMEOUT, &ClientSecurity::default())
            .await
            .expect("the server serves");
        check(
            &url,
            "clothfit.test.Up",
            TIMEOUT,
            &ClientSecurity::default(),
        )
        .await
        .expect("the service serves");
    }

    #[tokio::test]
    async fn not_serving_and_unknown_services_are_unhealthy() {
        let url = health_server().await;
        let down = check(
            &url,
            "clothfit.test.Down",
            TIMEOUT,
            &ClientSecurity::default(),
        )
        .await;
        assert!(
            matches!(
                &down,
                Err(HealthError::NotServing { status: ServingStatus::NotServing, service, .. })
                    if service == "clothfit.test.Down"
            ),
            "{down:?}"
        );
        let unknown = check(
            &url,
            "clothfit.test.Missing",
            TIMEOUT,
            &ClientSecurity::default(),
        )
        .await;
        assert!(
            matches!(
                &unknown,
                Err(HealthError::Failed {
                    code: tonic::Code::NotFound,
                    ..
                })
            ),
            "{unknown:?}"
        );
    }

    #[tokio::test]
    async fn a_closed_port_is_unreachable() {
        // Bound and dropped: nothing listens there any more.
        let addr = TcpListener::bind("127.0.0.1:0")
            .await
            .and_then(|l| l.local_addr())
            .expect("a free port");
        let closed = check(
            &format!("http://{addr}"),
            "",
            TIMEOUT,
            &ClientSecurity::default(),
        )
        .await;
        assert!(
            matches!(&closed, Err(HealthError::Unreachable { .. })),
            "{closed:?}"
        );
        let message = closed.map_err(|e| e.to_string()).unwrap_err();
        assert!(message.starts_with("cannot reach http://"), "{message}");
    }

    #[tokio::test]
    async fn a_silent_server_times_out() {
        // Accepts connections but never speaks HTTP/2.
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let url = format!("http://{}", listener.local_addr().expect("address"));
        tokio::spawn(async move {
            let mut held = Vec::new();
            while let Ok((socket, _)) = listener.accept().await {
                held.push(socket);
            }
        });
        let started = std::time::Instant::now();
        let silent = check(
            &url,
            "",
            Duration::from_millis(300),
            &ClientSecurity::default(),
        )
        .await;
        assert!(
            matches!(&silent, Err(HealthError::TimedOut { .. })),
            "{silent:?}"
        );
        assert!(
            started.elapsed() < Duration::from_secs(3),
            "took {:?}",
            started.elapsed()
        );
    }

    #[tokio::test]
    async fn a_bad_url_is_named() {
        let bad = check("not a url", "", TIMEOUT, &ClientSecurity::default()).await;
        assert!(matches!(&bad, Err(HealthError::Security(_))), "{bad:?}");
    }
}
