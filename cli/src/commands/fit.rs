//! `clothfit fit`: the two-layer fit on this machine, written as a result directory.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::{Context, Result};
use clothfit_cloth::io::{read_obj, read_truth_driven, read_truth_fabric};
use clothfit_cloth::scene::{CameraUse, InitialPose, RunResult, SceneData};
use clothfit_coordinator::apps::Progress;
use clothfit_coordinator::fit::{fit_local, FitConfig, FitOutcome};
use clothfit_coordinator::service::{check_options, fit_config};
use tracing::{info, warn};

use crate::accuracy::{driven_errors, mean, percent_error, vertex_error};
use crate::args::FitArgs;
use crate::commands::service::{candidates_bar, job_options, runtime};
use crate::output::mesh_path;
use crate::plots::{error_per_frame, line_plot, Series};
use crate::run_writer::{print_summary, write_run, RunFrames};
use crate::scene_input;

/// Fits the scene on `--threads` threads of this process: the coordinator's two-layer fit with
/// its trials on a local thread pool. A distributed fit runs the same trials to the same
/// result; here they skip the service's round trips, which cost a tenth of the time when each
/// is a frame step of a few milliseconds.
pub fn run(args: &FitArgs) -> Result<()> {
    let mut data = scene_input::load(&args.scene)?;
    if args.job.estimate_pose {
        data.scene.initial = InitialPose::Estimate;
    }
    let options = job_options(&args.job);
    check_options(&options, data.scene.frames)
        .map_err(|s| anyhow::anyhow!("{}: {}", args.scene.display(), s.message()))?;
    let config = FitConfig {
        threads: args.threads as usize,
        ..fit_config(&options)
    };
    // Shared with the fit's thread rather than copied: it holds every mask.
    let data = Arc::new(data);
    let bar = candidates_bar(config.outer.max_evaluations.unwrap_or(0).max(1));
    let progress = {
        let bar = bar.clone();
        move |p: &Progress| {
            bar.set_position(p.evaluations);
            bar.set_message(p.best_value.map_or("-".into(), |b| format!("{b:.4}")));
        }
    };
    let cancel = Arc::new(AtomicBool::new(false));
    let outcome = runtime()?.block_on(async {
        let fit = tokio::task::spawn_blocking({
            let (data, cancel) = (Arc::clone(&data), Arc::clone(&cancel));
            move || fit_local(&data, &config, progress, cancel)
        });
        tokio::pin!(fit);
        tokio::select! {
            outcome = &mut fit => outcome,
            _ = tokio::signal::ctrl_c() => {
                warn!("cancelled: writing the best result found so far");
                cancel.store(true, Ordering::Relaxed);
                fit.await
            }
        }
    });
    bar.finish_and_clear();
    let outcome = outcome.context("the fit stopped abnormally")??;
    if outcome.cancelled {
        warn!("the fit was cancelled: this is the best result found until then");
    }
    report(&args.out, Some(&args.scene), &data, &outcome, args.threads)
}

/// Writes a fit's result directory and prints its summary, with the accuracy against the
/// truth when `scene_dir` holds one.
pub fn report(
    out: &Path,
    scene_dir: Option<&Path>,
    data: &SceneData,
    outcome: &FitOutcome,
    workers: u32,
) -> Result<()> {
    let run = RunFrames {
        fabric: outcome.fabric,
        pose: outcome.pose,
        driven: &outcome.best.driven,
        positions: &outcome.best.positions,
        evaluations: outcome.outer_evaluations,
        wall_seconds: outcome.wall.as_secs_f64(),
        workers,
    };
    let result = write_run(out, data, &run)?;
    write_plots(out, &result, outcome);
    info!(
        out = %out.display(),
        outer = outcome.outer_evaluations,
        abandoned = outcome.abandoned,
        inner = outcome.inner_evaluations,
        wall_s = outcome.wall.as_secs_f64(),
        "fit written"
    );
    print_summary(&result);
    println!(
        "fabric: {}",
        data.scene
            .free
            .iter()
            .map(|f| format!("{} = {:.5}", f.param.name(), outcome.fabric.get(f.param)))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "{} fabric candidates ({} stopped early), {} one-frame simulations, {:.1} s",
        outcome.outer_evaluations,
        outcome.abandoned,
        outcome.inner_evaluations,
        outcome.wall.as_secs_f64()
    );
    if let Some(report) = scene_dir.and_then(|dir| truth_report(dir, data, &result, outcome)) {
        println!("{report}");
    }
    Ok(())
}

fn write_plots(out: &Path, result: &RunResult, outcome: &FitOutcome) {
    // The best error only changes at improvements: draw it as steps.
    let progress = |x: fn(&clothfit_coordinator::apps::HistoryEntry) -> f64| {
        let mut points: Vec<(f64, f64)> = Vec::new();
        for h in &outcome.history {
            if let Some(&(_, last)) = points.last() {
                points.push((x(h), last));
            }
            points.push((x(h), h.best_value));
        }
        Series {
            name: "best outer error".into(),
            points,
        }
    };
    let plots = [
        error_per_frame(out, result),
        line_plot(
            &out.join("plots/progress_evaluations.png"),
            "Fit progress",
            "fabric candidates evaluated",
            "best total error",
            &[progress(|h| h.evaluation as f64)],
        ),
        line_plot(
            &out.join("plots/progress_time.png"),
            "Fit progress",
            "wall time (s)",
            "best total error",
            &[progress(|h| h.elapsed.as_secs_f64())],
        ),
    ];
    for p in plots {
        if let Err(e) = p {
            warn!("plot not written: {e:#}");
        }
    }
}

/// Accuracy against a synthetic scene's truth, when it has one.
fn truth_report(
    scene_dir: &Path,
    data: &SceneData,
    result: &RunResult,
    outcome: &FitOutcome,
) -> Option<String> {
    let truth = scene_dir.join("truth");
    let fabric = read_truth_fabric(&truth.join("fabric.toml")).ok()?;
    let driven = read_truth_driven(&truth.join("driven.csv")).ok()?;
    let mut lines = Vec::new();
    for f in &data.scene.free {
        let (found, true_value) = (outcome.fabric.get(f.param), fabric.get(f.param));
        lines.push(format!(
            "  {}: {:.5} (truth {:.5}, {:+.1} %)",
            f.param.name(),
            found,
            true_value,
            percent_error(found, true_value)
        ));
    }
    let driven_err = driven_errors(&outcome.best.driven, &driven);
    if !driven_err.is_empty() {
        let max = driven_err.iter().copied().fold(0.0, f64::max);
        lines.push(format!(
            "  driven points: mean error {:.1} mm, max {:.1} mm",
            1e3 * mean(&driven_err),
            1e3 * max
        ));
    }
    // The true meshes are compared when they have the scene's grid (as synthetic scenes do).
    let grid = &data.scene.grid;
    let mut vertex = Vec::new();
    for (frame, positions) in outcome.best.positions.iter().enumerate() {
        let Ok((true_positions, _)) = read_obj(&mesh_path(&truth, frame as u32)) else {
            break;
        };
        if true_positions.len() != grid.len() {
            break;
        }
        vertex.push(vertex_error(grid, positions, grid, &true_positions));
    }
    if !vertex.is_empty() {
        lines.push(format!(
            "  mean vertex distance to the true mesh: {:.1} mm",
            1e3 * mean(&vertex)
        ));
    }
    let validate: Vec<f64> = result
        .frames
        .iter()
        .flat_map(|f| {
            f.cameras
                .values()
                .filter(|c| c.usage == CameraUse::Validate)
                .map(|c| c.iou)
        })
        .collect();
    if !validate.is_empty() {
        let min = validate.iter().copied().fold(1.0, f64::min);
        lines.push(format!(
            "  validation IoU: mean {:.4}, min {min:.4}",
            mean(&validate)
        ));
    }
    Some(format!("against the truth:\n{}", lines.join("\n")))
}
