//! `clothfit bench service`: the distributed fit's throughput against the number of workers,
//! and what the RPCs cost on top of the evaluations.

use std::io::Write;
use std::time::Instant;

use anyhow::{ensure, Context, Result};
use clothfit_proto as pb;

use crate::args::BenchServiceArgs;
use crate::commands::service::{fit_on, job_request, runtime, LocalCluster};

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
    let request = job_request(
        &scene,
        "bench",
        false,
        pb::JobOptions {
            max_evaluations: Some(args.evaluations),
            early_abandon: Some(false),
            deterministic: Some(args.deterministic),
            ..Default::default()
        },
    )?;
    println!(
        "{:>7} {:>8} {:>7} {:>10} {:>9} {:>10} {:>9}",
        "workers", "wall s", "evals", "evals/s", "speedup", "rpc ms", "overhead"
    );
    let mut csv = vec![
        "workers,wall_s,outer_evaluations,evaluations_per_s,speedup,round_trip_s,worker_s,overhead_pct"
            .to_string(),
    ];
    let rt = runtime()?;
    let mut first: Option<(f64, pb::FitResult)> = None;
    for &n in &args.workers {
        let (wall, result, stats) = rt.block_on(async {
            let cluster = LocalCluster::start(n as usize).await?;
            let started = Instant::now();
            let result = fit_on(&cluster.connect_args(), request.clone()).await;
            let wall = started.elapsed().as_secs_f64();
            let stats = cluster.pool().stats();
            cluster.shutdown().await;
            anyhow::Ok((wall, result?, stats))
        })?;
        let fit = result.fit.context("a result without its fit")?;
        let rate = fit.outer_evaluations as f64 / wall;
        let speedup = first.as_ref().map_or(1.0, |(r, _)| rate / r);
        // What the coordinator waited beyond the workers' own evaluation time.
        let overhead = (stats.round_trip_s - stats.worker_s).max(0.0);
        let per_call_ms = 1e3 * overhead / stats.answered.max(1) as f64;
        let overhead_pct = 100.0 * overhead / stats.worker_s.max(f64::MIN_POSITIVE);
        println!(
            "{n:>7} {wall:>8.2} {:>7} {rate:>10.3} {speedup:>8.2}× {per_call_ms:>10.2} {overhead_pct:>8.2}%",
            fit.outer_evaluations
        );
        csv.push(format!(
            "{n},{wall:.3},{},{rate:.4},{speedup:.3},{:.4},{:.4},{overhead_pct:.3}",
            fit.outer_evaluations, stats.round_trip_s, stats.worker_s
        ));
        match &first {
            None => first = Some((rate, fit)),
            Some((_, reference)) if args.deterministic => ensure!(
                reference.fabric == fit.fabric && reference.frame_errors == fit.frame_errors,
                "{n} workers found a different fit than {} (deterministic mode should not)",
                args.workers[0]
            ),
            Some(_) => {}
        }
    }
    if let Some(path) = &args.csv {
        let mut f =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        writeln!(f, "{}", csv.join("\n")).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
