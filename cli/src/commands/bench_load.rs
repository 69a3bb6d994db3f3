//! `clothfit bench load`: the service under load. Starts a coordinator process and worker
//! processes on loopback, submits many small jobs at once, waits for all of them, and reports
//! the wall time, jobs and evaluations per second, and the coordinator's peak memory.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{bail, ensure, Context, Result};
use clothfit_coordinator::service::{is_finished, state_name};
use clothfit_proto as pb;

use crate::args::{BenchLoadArgs, ConnectArgs};
use crate::commands::demo::Processes;
use crate::commands::service::{connect, runtime, scene_request};

/// How often the jobs' states are read while waiting.
const POLL: Duration = Duration::from_millis(200);

pub fn run(args: &BenchLoadArgs) -> Result<()> {
    let dir = std::env::temp_dir().join(format!("clothfit-bench-load-{}", std::process::id()));
    let scene = dir.join("scene");
    crate::commands::synth::write_fit_scene(&scene, args.resolution, args.frames)?;
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let request = scene_request(
        &scene,
        "bench load",
        false,
        pb::JobOptions {
            max_evaluations: Some(args.evaluations),
            ..Default::default()
        },
    )?;

    let mut processes = Processes::default();
    let max_jobs = args.jobs.max(64).to_string();
    let url = processes.start_cluster(
        &dir.join("store"),
        &["--max-jobs", &max_jobs],
        args.workers,
        &logs,
    )?;
    let coordinator = ConnectArgs::plain(url);
    println!(
        "{} jobs ({}×{} particles, {} frames, {} evaluations each) on {} worker processes; logs in {}",
        args.jobs,
        args.resolution,
        args.resolution,
        args.frames,
        args.evaluations,
        args.workers,
        logs.display()
    );

    let (wall, evaluations) = runtime()?.block_on(load(&coordinator, &request, args.jobs))?;
    let pid = processes
        .pid("coordinator")
        .context("the coordinator process is gone")?;
    let peak = peak_memory_kib(pid)?;
    drop(processes);

    let jobs = f64::from(args.jobs);
    println!(
        "wall {wall:.2} s, {:.2} jobs/s, {:.2} evaluations/s ({evaluations} in all), coordinator peak memory {:.1} MiB (VmHWM)",
        jobs / wall,
        evaluations as f64 / wall,
        peak as f64 / 1024.0
    );
    if let Err(e) = std::fs::remove_dir_all(&dir) {
        tracing::debug!("removing {}: {e}", dir.display());
    }
    Ok(())
}

/// Submits `jobs` copies of `request` at once and waits until all finish; returns the wall
/// time from the first submission and the outer evaluations of all jobs. A job that does not
/// succeed is an error.
async fn load(
    coordinator: &ConnectArgs,
    request: &pb::SubmitJobRequest,
    jobs: u32,
) -> Result<(f64, u64)> {
    let client = connect(coordinator).await?;
    let started = Instant::now();
    let submissions = (0..jobs).map(|k| {
        let mut client = client.clone();
        let mut request = request.clone();
        request.name = format!("bench load {k}");
        async move { client.submit_job(request).await }
    });
    let mut ids = Vec::new();
    for (k, submitted) in futures::future::join_all(submissions)
        .await
        .into_iter()
        .enumerate()
    {
        let response = submitted
            .map_err(|s| anyhow::anyhow!("submitting job {k}: {:?}: {}", s.code(), s.message()))?;
        ids.push(response.into_inner().job_id);
    }
    loop {
        let listed = client
            .clone()
            .list_jobs(pb::ListJobsRequest {})
            .await
            .map_err(|s| anyhow::anyhow!("listing the jobs: {}", s.message()))?
            .into_inner()
            .jobs;
        let ours: Vec<&pb::Job> = listed.iter().filter(|j| ids.contains(&j.id)).collect();
        ensure!(
            ours.len() == ids.len(),
            "the coordinator lists {} of the {} jobs submitted",
            ours.len(),
            ids.len()
        );
        if let Some(bad) = ours
            .iter()
            .find(|j| is_finished(j.state) && j.state != pb::JobState::Succeeded as i32)
        {
            bail!(
                "job {} ended {}: {}",
                bad.id,
                state_name(bad.state),
                bad.message
            );
        }
        if ours.iter().all(|j| is_finished(j.state)) {
            let wall = started.elapsed().as_secs_f64();
            return Ok((wall, ours.iter().map(|j| j.evaluations).sum()));
        }
        tokio::time::sleep(POLL).await;
    }
}

/// The peak resident memory of process `pid`, KiB (`VmHWM` in `/proc/<pid>/status`).
fn peak_memory_kib(pid: u32) -> Result<u64> {
    let path = Path::new("/proc").join(pid.to_string()).join("status");
    let status =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    vm_hwm(&status).with_context(|| format!("{}: no VmHWM line", path.display()))
}

fn vm_hwm(status: &str) -> Option<u64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().strip_suffix("kB"))
        .and_then(|v| v.trim().parse().ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_memory_is_read_from_the_status_text() {
        let status = "Name:\tclothfit\nVmPeak:\t  900 kB\nVmHWM:\t   81234 kB\nVmRSS:\t 70000 kB\n";
        assert_eq!(vm_hwm(status), Some(81234));
        assert_eq!(vm_hwm("Name:\tclothfit\n"), None);
        // This process has one.
        assert!(peak_memory_kib(std::process::id()).expect("readable") > 0);
    }
}
