//! The client commands `submit`, `watch`, `result`, `jobs` and `cancel`, which talk to a
//! coordinator (`clothfit coordinator` runs one: `clothfit_coordinator::cli`), and the
//! in-process cluster of `fit` and the benchmarks.

use std::path::Path;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clothfit_cloth::scene::InitialPose;
use clothfit_coordinator::service::{
    decode_scene, fit_outcome, is_finished, state_name, CoordinatorOptions, CoordinatorService,
    Dispatcher,
};
use clothfit_proto as pb;
use clothfit_proto::coordinator_client::CoordinatorClient;
use clothfit_proto::security::{error_chain, AuthChannel};
use clothfit_worker::{serve, WorkerOptions, WorkerService};
use indicatif::{ProgressBar, ProgressStyle};
use tracing::{info, warn};

use crate::args::{ConnectArgs, JobArgs, JobOptionArgs, ResultArgs, SubmitArgs};

/// Largest message the client accepts (a result carries every frame's mesh).
const MAX_MESSAGE: usize = 1 << 30;

/// A current-thread runtime for one client command.
pub fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the runtime")
}

pub async fn connect(args: &ConnectArgs) -> Result<CoordinatorClient<AuthChannel>> {
    let security = args.security.client()?;
    let endpoint = security
        .endpoint(&args.coordinator)
        .context("--coordinator")?
        .connect_timeout(Duration::from_secs(5));
    let channel = endpoint.connect().await.map_err(|e| {
        anyhow::anyhow!(
            "cannot reach the coordinator at {}: {}",
            args.coordinator,
            error_chain(&e)
        )
    })?;
    Ok(CoordinatorClient::new(security.intercept(channel))
        .max_decoding_message_size(MAX_MESSAGE)
        .max_encoding_message_size(MAX_MESSAGE))
}

fn status(e: tonic::Status) -> anyhow::Error {
    // A transport failure (e.g. plain text to a TLS port) says what happened only in its source.
    let detail = match std::error::Error::source(&e).map(error_chain) {
        Some(chain) if chain.starts_with(e.message()) => chain,
        Some(chain) => format!("{}: {chain}", e.message()),
        None => e.message().to_string(),
    };
    anyhow::anyhow!("{:?}: {detail}", e.code())
}

/// Reads a scene directory into a job request with the options of `args`.
pub fn job_request(scene: &Path, name: &str, args: &JobOptionArgs) -> Result<pb::SubmitJobRequest> {
    scene_request(scene, name, args.estimate_pose, job_options(args))
}

/// Reads a scene directory into a job request.
pub fn scene_request(
    scene: &Path,
    name: &str,
    estimate_pose: bool,
    options: pb::JobOptions,
) -> Result<pb::SubmitJobRequest> {
    let (data, mut bundle) = crate::scene_input::bundle(scene)?;
    if estimate_pose {
        let mut scene = data.scene;
        scene.initial = InitialPose::Estimate;
        bundle.scene_toml = scene.to_toml_string();
    }
    Ok(pb::SubmitJobRequest {
        scene: Some(bundle),
        options: Some(options),
        name: name.to_string(),
    })
}

/// The job options the flags ask for: a flag not given leaves its option to the coordinator.
pub fn job_options(args: &JobOptionArgs) -> pb::JobOptions {
    let off = |flag: bool| flag.then_some(false);
    let on = |flag: bool| flag.then_some(true);
    pb::JobOptions {
        frames: args.frames,
        max_evaluations: args.max_evaluations,
        early_abandon: off(args.no_early_abandon),
        warm_start: off(args.no_warm_start),
        deterministic: None,
        frame_steps: off(args.whole_trials),
        continuation: off(args.no_continuation),
        adaptive_step: on(args.adaptive_step),
        guide: off(args.no_guide),
        lookaheads: args.lookaheads.clone(),
        search_resolution: args.search_resolution,
        frame_wave: args.frame_wave,
        frame_tolerance: args.frame_tolerance_mm.map(|mm| mm * 1e-3),
        search_frame_tolerance: args.search_frame_tolerance_mm.map(|mm| mm * 1e-3),
        cache: off(args.no_cache),
        memo: off(args.no_memo),
        rescue: on(args.rescue),
        untracked_search: on(args.untracked_search),
        print_search: on(args.print_search),
        smoothness: args.smoothness,
        search_smoothness: args.search_smoothness,
        result_smoothness: args.result_smoothness.clone(),
    }
}

pub fn submit(args: &SubmitArgs) -> Result<()> {
    let request = job_request(&args.scene, &args.name, &args.job)?;
    runtime()?.block_on(async {
        let mut client = connect(&args.connect).await?;
        let id = client
            .submit_job(request)
            .await
            .map_err(status)?
            .into_inner()
            .job_id;
        println!("{id}");
        if args.watch {
            watch_job(&args.connect, &id).await?;
        }
        Ok(())
    })
}

/// Submits `request`, follows it (Ctrl-C cancels it and keeps its best result) and fetches
/// its result.
pub async fn fit_on(
    connect_args: &ConnectArgs,
    request: pb::SubmitJobRequest,
) -> Result<pb::JobResult> {
    let mut client = connect(connect_args).await?;
    let id = client
        .submit_job(request)
        .await
        .map_err(|s| anyhow::anyhow!("submitting: {}", s.message()))?
        .into_inner()
        .job_id;
    info!(job = %id, "submitted");
    let watch = watch_job(connect_args, &id);
    tokio::pin!(watch);
    let job = tokio::select! {
        job = &mut watch => job?,
        _ = tokio::signal::ctrl_c() => {
            warn!("cancelled: writing the best result found so far");
            client
                .cancel_job(pb::CancelJobRequest { job_id: id.clone() })
                .await
                .map_err(|s| anyhow::anyhow!("cancelling: {}", s.message()))?;
            watch.await?
        }
    };
    if job.state == pb::JobState::Failed as i32 {
        bail!("the fit failed: {}", job.message);
    }
    client
        .get_result(pb::GetResultRequest { job_id: id.clone() })
        .await
        .map(tonic::Response::into_inner)
        .map_err(|s| anyhow::anyhow!("fetching the result: {}", s.message()))
}

pub fn watch(args: &JobArgs) -> Result<()> {
    runtime()?.block_on(async {
        let job = watch_job(&args.connect, &args.job).await?;
        print_job(&job);
        Ok(())
    })
}

/// A progress bar of a fit's fabric candidates, out of `len`, and its best error.
pub fn candidates_bar(len: u64) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} fabric candidates, best {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(Duration::from_millis(500));
    bar
}

/// Follows a job with a progress bar until it finishes, reconnecting while the coordinator
/// restarts; returns its final state.
pub async fn watch_job(connect_args: &ConnectArgs, id: &str) -> Result<pb::Job> {
    // Unusable security flags fail now rather than as five minutes of reconnecting.
    connect_args.security.client()?;
    let bar = candidates_bar(1);
    let mut outage = Duration::ZERO;
    loop {
        match follow(connect_args, id, &bar).await {
            Ok(Some(job)) => {
                bar.finish_and_clear();
                return Ok(job);
            }
            Ok(None) => {}
            Err(e)
                if e.downcast_ref::<tonic::Status>().is_some_and(|s| {
                    matches!(
                        s.code(),
                        tonic::Code::NotFound
                            | tonic::Code::Unauthenticated
                            | tonic::Code::PermissionDenied
                    )
                }) =>
            {
                bar.finish_and_clear();
                return Err(e);
            }
            Err(e) => {
                if outage >= Duration::from_secs(300) {
                    bar.finish_and_clear();
                    return Err(e.context("the coordinator has been unreachable for 5 minutes"));
                }
                bar.set_message(format!("(reconnecting: {e:#})"));
            }
        }
        tokio::time::sleep(Duration::from_secs(1)).await;
        outage += Duration::from_secs(1);
    }
}

/// One connection's worth of watching: `Some(job)` once it finished, `None` if the stream
/// ended early.
async fn follow(
    connect_args: &ConnectArgs,
    id: &str,
    bar: &ProgressBar,
) -> Result<Option<pb::Job>> {
    let mut client = connect(connect_args).await?;
    let mut stream = client
        .watch_job(pb::WatchJobRequest {
            job_id: id.to_string(),
        })
        .await?
        .into_inner();
    while let Some(event) = stream.message().await? {
        let Some(job) = event.job else { continue };
        bar.set_length(job.max_evaluations.max(1));
        bar.set_position(job.evaluations);
        if let Some(best) = job.best_error {
            bar.set_message(format!("{best:.4} ({})", state_name(job.state)));
        } else {
            bar.set_message(format!("- ({})", state_name(job.state)));
        }
        if is_finished(job.state) {
            return Ok(Some(job));
        }
    }
    Ok(None)
}

fn print_job(job: &pb::Job) {
    let best = job.best_error.map_or("-".into(), |b| format!("{b:.4}"));
    let message = if job.message.is_empty() {
        String::new()
    } else {
        format!("  {}", job.message)
    };
    println!(
        "{}  {:<9}  {:>3}/{:<3} evaluations  best {best}  {:.0} s  {}{message}",
        job.id,
        state_name(job.state),
        job.evaluations,
        job.max_evaluations,
        job.elapsed_s,
        job.name,
    );
}

pub fn jobs(args: &ConnectArgs) -> Result<()> {
    runtime()?.block_on(async {
        let jobs = connect(args)
            .await?
            .list_jobs(pb::ListJobsRequest {})
            .await
            .map_err(status)?
            .into_inner()
            .jobs;
        if jobs.is_empty() {
            println!("no jobs");
        }
        for job in &jobs {
            print_job(job);
        }
        Ok(())
    })
}

pub fn cancel(args: &JobArgs) -> Result<()> {
    runtime()?.block_on(async {
        let job = connect(&args.connect)
            .await?
            .cancel_job(pb::CancelJobRequest {
                job_id: args.job.clone(),
            })
            .await
            .map_err(status)?
            .into_inner();
        println!("cancelling {}", job.id);
        Ok(())
    })
}

pub fn result(args: &ResultArgs) -> Result<()> {
    let result = runtime()?.block_on(async {
        connect(&args.connect)
            .await?
            .get_result(pb::GetResultRequest {
                job_id: args.job.clone(),
            })
            .await
            .map(tonic::Response::into_inner)
            .map_err(status)
    })?;
    write_result(&args.out, args.scene.as_deref(), &result, 0)
}

/// Writes a job's result as `clothfit fit` writes its own; `workers` is recorded in
/// `result.json` (0 when unknown).
pub fn write_result(
    out: &Path,
    scene_dir: Option<&Path>,
    result: &pb::JobResult,
    workers: u32,
) -> Result<()> {
    let Some(bundle) = &result.scene else {
        bail!("the coordinator sent a result without its scene");
    };
    let data = decode_scene(bundle).map_err(status)?;
    let fit = result
        .fit
        .as_ref()
        .context("the coordinator sent a result without its fit")?;
    let outcome = fit_outcome(fit).context("the coordinator sent an unusable result")?;
    if outcome.cancelled {
        warn!("the job was cancelled: this is the best result found until then");
    }
    crate::commands::fit::report(out, scene_dir, &data, &outcome, workers)
}

/// A coordinator (in-memory store) and workers in this process, on loopback ports.
pub struct LocalCluster {
    url: String,
    worker_urls: Vec<String>,
    pool: Dispatcher,
    stop: tokio::sync::watch::Sender<bool>,
    servers: Vec<tokio::task::JoinHandle<()>>,
}

impl LocalCluster {
    /// Starts a coordinator with `options` and `workers` one-thread workers registered with it.
    pub async fn start(workers: usize, options: &CoordinatorOptions) -> Result<LocalCluster> {
        let (stop, stopped) = tokio::sync::watch::channel(false);
        let until_stopped = move || {
            let mut stopped = stopped.clone();
            async move {
                let _ = stopped.wait_for(|s| *s).await;
            }
        };
        let service = CoordinatorService::start(options).context("starting the coordinator")?;
        let pool = service.pool().clone();
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let url = format!("http://{}", listener.local_addr()?);
        let mut servers = vec![tokio::spawn({
            let stop = until_stopped();
            async move {
                if let Err(e) = service.serve(listener, stop).await {
                    warn!("the coordinator stopped: {e}");
                }
            }
        })];
        let mut worker_urls = Vec::new();
        for _ in 0..workers.max(1) {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
            let advertise = format!("http://{}", listener.local_addr()?);
            worker_urls.push(advertise.clone());
            let worker = WorkerService::new(WorkerOptions {
                threads: 1,
                ..WorkerOptions::default()
            });
            let (coordinator, stop) = (url.clone(), until_stopped());
            servers.push(tokio::spawn(async move {
                if let Err(e) = serve(worker, listener, Some((coordinator, advertise)), stop).await
                {
                    warn!("a worker stopped: {e}");
                }
            }));
        }
        Ok(LocalCluster {
            url,
            worker_urls,
            pool,
            stop,
            servers,
        })
    }

    /// The workers' URLs.
    pub fn worker_urls(&self) -> &[String] {
        &self.worker_urls
    }

    /// The coordinator's worker pool.
    pub fn pool(&self) -> &Dispatcher {
        &self.pool
    }

    pub fn connect_args(&self) -> ConnectArgs {
        ConnectArgs::plain(self.url.clone())
    }

    /// Stops the servers and waits for them.
    pub async fn shutdown(self) {
        let _ = self.stop.send(true);
        for s in self.servers {
            let _ = s.await;
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;
    use crate::args::{Cli, Command};

    fn options(command: &[&str], flags: &[&str]) -> pb::JobOptions {
        let args = ["clothfit"].iter().chain(command).chain(flags).copied();
        match Cli::try_parse_from(args).map(|cli| cli.command) {
            Ok(Command::Fit(f)) => job_options(&f.job),
            Ok(Command::Submit(s)) => job_options(&s.job),
            other => panic!("not fit or submit: {other:?}"),
        }
    }

    #[test]
    fn fit_and_submit_ask_for_the_same_options() {
        let fit = ["fit", "s", "--out", "o"];
        let submit = ["submit", "s", "--coordinator", "http://127.0.0.1:1"];
        assert_eq!(options(&fit, &[]), pb::JobOptions::default());
        assert_eq!(options(&submit, &[]), pb::JobOptions::default());

        let flags = [
            "--frames=12",
            "--max-evaluations=7",
            "--no-early-abandon",
            "--no-continuation",
            "--no-warm-start",
            "--adaptive-step",
            "--no-guide",
            "--whole-trials",
            "--lookaheads=1,2",
            "--search-resolution=10",
            "--frame-wave=0",
            "--frame-tolerance-mm=3",
            "--search-frame-tolerance-mm=4",
            "--no-cache",
            "--no-memo",
            "--rescue",
            "--untracked-search",
            "--print-search",
            "--smoothness=1",
            "--search-smoothness=2",
            "--result-smoothness=0,5",
        ];
        let asked = options(&fit, &flags);
        assert_eq!(asked, options(&submit, &flags));
        let expected = pb::JobOptions {
            frames: Some(12),
            max_evaluations: Some(7),
            early_abandon: Some(false),
            warm_start: Some(false),
            deterministic: None,
            frame_steps: Some(false),
            continuation: Some(false),
            adaptive_step: Some(true),
            guide: Some(false),
            lookaheads: vec![1.0, 2.0],
            search_resolution: Some(10),
            frame_wave: Some(0),
            frame_tolerance: Some(3e-3),
            search_frame_tolerance: Some(4e-3),
            cache: Some(false),
            memo: Some(false),
            rescue: Some(true),
            untracked_search: Some(true),
            print_search: Some(true),
            smoothness: Some(1.0),
            search_smoothness: Some(2.0),
            result_smoothness: vec![0.0, 5.0],
        };
        assert_eq!(asked, expected);
    }
}
