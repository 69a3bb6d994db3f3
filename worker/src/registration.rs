//! Staying registered with the coordinator: register, heartbeat, and start over (with
//! exponential backoff) whenever the coordinator is unreachable or has forgotten the worker.

use std::time::Duration;

use clothfit_proto::coordinator_client::CoordinatorClient;
use clothfit_proto::{self as pb};
use tracing::{debug, info, warn};

const FIRST_RETRY: Duration = Duration::from_millis(200);
const LAST_RETRY: Duration = Duration::from_secs(5);

/// Registers the worker reachable at `advertise` with the coordinator at `coordinator` and
/// heartbeats for as long as the future runs.
pub async fn keep_registered(coordinator: String, advertise: String, threads: u32, name: String) {
    let mut retry = FIRST_RETRY;
    loop {
        match register_and_beat(&coordinator, &advertise, threads, &name).await {
            Ok(()) => retry = FIRST_RETRY, // Forgotten by the coordinator: register again now.
            Err(e) => {
                debug!(%coordinator, "coordinator unreachable: {e}; retrying in {retry:?}");
                tokio::time::sleep(retry).await;
                retry = (retry * 2).min(LAST_RETRY);
            }
        }
    }
}

/// Registers once and heartbeats until the coordinator forgets the worker (`Ok`) or cannot
/// be reached (`Err`).
async fn register_and_beat(
    coordinator: &str,
    advertise: &str,
    threads: u32,
    name: &str,
) -> Result<(), String> {
    let mut client = CoordinatorClient::connect(coordinator.to_string())
        .await
        .map_err(|e| e.to_string())?;
    let registered = client
        .register_worker(pb::RegisterWorkerRequest {
            url: advertise.to_string(),
            threads,
            name: name.to_string(),
        })
        .await
        .map_err(|e| e.message().to_string())?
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
            Err(e) => return Err(e.message().to_string()),
        }
    }
}
