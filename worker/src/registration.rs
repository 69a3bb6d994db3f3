//! Staying registered with the coordinator: register, heartbeat, and start over (with
//! exponential backoff) whenever the coordinator is unreachable or has forgotten the worker.

use std::time::Duration;

use clothfit_proto::coordinator_client::CoordinatorClient;
use clothfit_proto::security::{error_chain, ClientSecurity};
use clothfit_proto::{self as pb};
use tonic::Code;
use tracing::{debug, info, warn};

const FIRST_RETRY: Duration = Duration::from_millis(200);
const LAST_RETRY: Duration = Duration::from_secs(5);

/// Registers the worker reachable at `advertise` with the coordinator at `coordinator`
/// (reached with `security`) and heartbeats for as long as the future runs.
pub async fn keep_registered(
    coordinator: String,
    advertise: String,
    threads: u32,
    name: String,
    security: ClientSecurity,
) {
    let mut retry = FIRST_RETRY;
    loop {
        match register_and_beat(&coordinator, &advertise, threads, &name, &security).await {
            Ok(()) => retry = FIRST_RETRY, // Forgotten by the coordinator: register again now.
            Err(e) => {
                if matches!(
                    e.code(),
                    Code::Unauthenticated | Code::PermissionDenied | Code::InvalidArgument
                ) {
                    // Retrying cannot help until someone fixes the token or the URL; say so
                    // every time.
                    warn!(%coordinator, "the coordinator refused this worker: {}", e.message());
                } else if retry == FIRST_RETRY {
                    warn!(%coordinator, "cannot register: {}; retrying", e.message());
                } else {
                    debug!(%coordinator, "coordinator unreachable: {}; retrying in {retry:?}", e.message());
                }
                tokio::time::sleep(retry).await;
                retry = (retry * 2).min(LAST_RETRY);
            }
        }
    }
}

/// Registers once and heartbeats until the coordinator forgets the worker (`Ok`) or cannot
/// be reached or refuses it (`Err`).
async fn register_and_beat(
    coordinator: &str,
    advertise: &str,
    threads: u32,
    name: &str,
    security: &ClientSecurity,
) -> Result<(), tonic::Status> {
    let endpoint = security
        .endpoint(coordinator)
        .map_err(|e| tonic::Status::invalid_argument(e.to_string()))?;
    let channel = endpoint
        .connect()
        .await
        .map_err(|e| tonic::Status::unavailable(error_chain(&e)))?;
    let mut client = CoordinatorClient::new(security.intercept(channel));
    let registered = client
        .register_worker(pb::RegisterWorkerRequest {
            url: advertise.to_string(),
            threads,
            name: name.to_string(),
        })
        .await?
        .into_inner();
    info!(worker = %registered.worker_id, %coordinator, "registered");
    let interval = Duration::from_millis(u64::from(registered.heartbeat_interval_ms.max(50)));
    loop {
        tokio::time::sleep(interval).await;
        let mut call = tonic::Request::new(pb::HeartbeatRequest {
            worker_id: registered.worker_id.clone(),
        });
        call.set_timeout(interval * 2);
        match client.heartbeat(call).await {
            Ok(r) if r.get_ref().known => {}
            Ok(_) => {
                warn!("the coordinator no longer knows this worker; registering again");
                return Ok(());
            }
            Err(e) => return Err(e),
        }
    }
}
