//! `clothfit bench service`: the distributed fit's throughput against the number of workers,
//! and what the RPCs cost on top of the evaluations.

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::{ensure, Context, Result};
use clothfit_coordinator::service::{CoordinatorOptions, DispatchConfig};
use clothfit_proto as pb;

use crate::args::BenchServiceArgs;
use crate::commands::service::{fit_on, runtime, scene_request, LocalCluster};

pub fn run(args: &BenchServiceArgs) -> Result<()> {
    ensure!(
        !args.workers.is_empty(),
        "--workers needs at least one count"
    );
    let scene = args.scene.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("clothfit-bench-service-{}", std::process::id()))
    });
    crate::commands::synth::write_fit_scene(&scene, args.resolution, args.frames)?;
    // Every candidate runs the whole clip, so runs differ only in how the work is spread.
    let request = scene_request(
        &scene,
        "bench",
        false,
        pb::JobOptions {
            max_evaluations: Some(args.evaluations),
            early_abandon: Some(false),
            deterministic: Some(args.deterministic),
            frame_steps: Some(!args.whole_trials),
            ..Default::default()
        },
    )?;
    ensure!(
        !args.queued_steps.is_empty(),
        "--queued-steps needs at least one count"
    );
    println!(
        "{:>7} {:>7} {:>8} {:>7} {:>10} {:>9} {:>10} {:>6}",
        "queued", "workers", "wall s", "evals", "evals/s", "speedup", "wait ms", "busy"
    );
    let mut csv = vec![
        "workers,wall_s,outer_evaluations,evaluations_per_s,speedup,round_trip_s,worker_s,overhead_pct,queued_steps,busy_pct"
            .to_string(),
    ];
    let rt = runtime()?;
    let mut first: Option<(f64, pb::FitResult)> = None;
    let mut probe = None;
    for &queued in &args.queued_steps {
        let options = CoordinatorOptions {
            dispatch: DispatchConfig {
                queued_steps: queued,
                ..DispatchConfig::default()
            },
            ..CoordinatorOptions::default()
        };
        for &n in &args.workers {
            let (wall, result, stats, rtt) = rt.block_on(async {
                let cluster = LocalCluster::start(n as usize, &options).await?;
                let started = Instant::now();
                let result = fit_on(&cluster.connect_args(), request.clone()).await;
                let wall = started.elapsed().as_secs_f64();
                let stats = cluster.pool().stats();
                let rtt = match cluster.worker_urls().first() {
                    Some(url) => Some(round_trip(url).await?),
                    None => None,
                };
                cluster.shutdown().await;
                anyhow::Ok((wall, result?, stats, rtt))
            })?;
            let fit = result.fit.context("a result without its fit")?;
            let rate = fit.outer_evaluations as f64 / wall;
            let speedup = first.as_ref().map_or(1.0, |(r, _)| rate / r);
            // What the coordinator waited beyond the workers' own evaluation time: the calls'
            // cost, and with queued steps the time they waited for a thread.
            let waited = (stats.round_trip_s - stats.worker_s).max(0.0);
            let per_call_ms = 1e3 * waited / stats.answered.max(1) as f64;
            let overhead_pct = 100.0 * waited / stats.worker_s.max(f64::MIN_POSITIVE);
            // The share of the workers' time spent evaluating.
            let busy_pct = 100.0 * stats.worker_s / (f64::from(n) * wall).max(f64::MIN_POSITIVE);
            println!(
                "{queued:>7} {n:>7} {wall:>8.2} {:>7} {rate:>10.3} {speedup:>8.2}× {per_call_ms:>10.2} {busy_pct:>5.1}%",
                fit.outer_evaluations
            );
            csv.push(format!(
                "{n},{wall:.3},{},{rate:.4},{speedup:.3},{:.4},{:.4},{overhead_pct:.3},{queued},{busy_pct:.2}",
                fit.outer_evaluations, stats.round_trip_s, stats.worker_s
            ));
            if let Some(rtt) = rtt.filter(|_| probe.is_none()) {
                probe = Some((rtt, stats.worker_s / fit.inner_evaluations.max(1) as f64));
            }
            match &first {
                None => first = Some((rate, fit)),
                Some((_, reference)) if args.deterministic => ensure!(
                    reference.fabric == fit.fabric && reference.frame_errors == fit.frame_errors,
                    "{n} workers with {queued} queued steps found a different fit than the \
                     first run (deterministic mode should not)"
                ),
                Some(_) => {}
            }
        }
    }
    if let Some((rtt, one_frame_s)) = probe {
        println!(
            "Worker RPC round trip (loopback, median of {PROBES}): {:.0} µs; one-frame evaluation: \
             {:.2} ms on average ({:.1} % of it)",
            rtt.as_secs_f64() * 1e6,
            one_frame_s * 1e3,
            100.0 * rtt.as_secs_f64() / one_frame_s.max(f64::MIN_POSITIVE)
        );
    }
    if let Some(path) = &args.csv {
        let mut f =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        writeln!(f, "{}", csv.join("\n")).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

const PROBES: usize = 500;

/// The median round trip of a minimal `Evaluate` call, answered at once (an unknown scene).
async fn round_trip(url: &str) -> Result<Duration> {
    let mut client = pb::worker_client::WorkerClient::connect(url.to_string())
        .await
        .with_context(|| format!("connecting to the worker at {url}"))?;
    let mut times = Vec::with_capacity(PROBES);
    for _ in 0..PROBES {
        let started = Instant::now();
        let answer = client
            .evaluate(pb::EvaluateRequest {
                scene_id: "round-trip-probe".into(),
                ..Default::default()
            })
            .await;
        times.push(started.elapsed());
        ensure!(
            matches!(&answer, Err(s) if s.code() == tonic::Code::FailedPrecondition),
            "the round-trip probe expected FAILED_PRECONDITION, got {answer:?}"
        );
    }
    times.sort();
    Ok(times[PROBES / 2])
}
