//! `clothfit fit`: the two-layer fit on this machine, written as a result directory.

use std::path::Path;

use anyhow::Result;
use clothfit_cloth::io::{read_obj, read_truth_driven, read_truth_fabric};
use clothfit_cloth::scene::{CameraUse, RunResult, SceneData};
use clothfit_coordinator::fit::FitOutcome;
use tracing::{info, warn};

use crate::accuracy::{driven_errors, mean, percent_error, vertex_error};
use crate::args::FitArgs;
use crate::commands::service::{fit_on, job_request, runtime, write_result, LocalCluster};
use crate::output::mesh_path;
use crate::plots::{error_per_frame, line_plot, Series};
use crate::run_writer::{print_summary, write_run, RunFrames};

/// Fits the scene with an embedded coordinator and `--threads` in-process workers: the same
/// code path as a distributed fit, over loopback.
pub fn run(args: &FitArgs) -> Result<()> {
    let request = job_request(&args.scene, "fit", &args.job)?;
    let result = runtime()?.block_on(async {
        let cluster = LocalCluster::start(args.threads as usize).await?;
        let result = fit_on(&cluster.connect_args(), request).await;
        cluster.shutdown().await;
        result
    })?;
    write_result(&args.out, Some(&args.scene), &result, args.threads)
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
