//! `clothfit bench fit`: the two-layer fit on a synthetic scene, timed with each of its savings
//! switched on and off, and scored against the truth.

use std::io::Write;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::{Context, Result};
use clothfit_cloth::dynamics::Substeps;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{ClothGrid, Fabric, Pose};
use clothfit_cloth::pipeline::FrameScorer;
use clothfit_cloth::scene::{CameraUse, InitialPose, SceneData};
use clothfit_cloth::synth::{lift_corner, LiftCornerParams};
use clothfit_coordinator::apps::AppsConfig;
use clothfit_coordinator::fit::{fit, FitConfig, FitOutcome, InnerConfig};

use crate::args::BenchFitArgs;
use crate::plots::{line_plot, Series};

/// One measured configuration.
struct Variant {
    name: &'static str,
    config: FitConfig,
}

pub fn run_fit(args: &BenchFitArgs) -> Result<()> {
    if args.sweep {
        return run_sweep(args);
    }
    let params = LiftCornerParams {
        resolution: args.resolution,
        frames: args.frames,
        ..LiftCornerParams::default()
    };
    let synth = lift_corner(&params).context("building the synthetic scene")?;
    let (mut data, truth_positions) = synth
        .render(&Pose::default())
        .context("simulating the synthetic scene")?;
    if args.estimate_pose {
        data.scene.initial = InitialPose::Estimate;
    }
    let base = FitConfig {
        threads: args.threads as usize,
        outer: AppsConfig {
            max_evaluations: Some(args.max_evaluations),
            ..FitConfig::default().outer
        },
        ..FitConfig::default()
    };
    let variants = [
        Variant {
            name: "default",
            config: base.clone(),
        },
        Variant {
            name: "no early abandonment",
            config: FitConfig {
                early_abandon: false,
                ..base.clone()
            },
        },
        Variant {
            name: "no warm start",
            config: FitConfig {
                inner: InnerConfig {
                    warm_start: false,
                    ..base.inner.clone()
                },
                ..base.clone()
            },
        },
        Variant {
            name: "no look-ahead",
            config: FitConfig {
                inner: InnerConfig {
                    lookahead: 0.0,
                    ..base.inner.clone()
                },
                ..base.clone()
            },
        },
    ];
    let selected: Vec<&Variant> = if args.quick {
        variants.iter().take(1).collect()
    } else {
        variants.iter().collect()
    };
    println!(
        "lift-corner {n}×{n}, {} frames, {} threads, ≤ {} fabric candidates",
        args.frames,
        args.threads,
        args.max_evaluations,
        n = args.resolution
    );
    let header = "variant,wall_s,outer_evaluations,abandoned,inner_evaluations,ms_per_inner,stretch_error_pct,bend_error_pct,driven_mm,vertex_mm,validation_iou_mean,validation_iou_min";
    let mut csv = vec![header.to_string()];
    println!(
        "{:<22} {:>8} {:>6} {:>6} {:>8} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "variant",
        "wall s",
        "outer",
        "aband.",
        "inner",
        "ms/inn",
        "stretch%",
        "bend%",
        "driv mm",
        "vert mm",
        "IoU avg",
        "IoU min"
    );
    for v in selected {
        let outcome = fit(&data, &v.config, |_| {}, Arc::new(AtomicBool::new(false)))
            .with_context(|| format!("fit `{}`", v.name))?;
        let truth = Truth {
            fabric: &synth.fabric,
            driven: &synth.driven,
            positions: &truth_positions,
            grid: &synth.scene.grid,
        };
        let m = measure(&data, &outcome, &truth)?;
        let ms_per_inner = 1e3 * outcome.wall.as_secs_f64() * args.threads as f64
            / outcome.inner_evaluations.max(1) as f64;
        println!(
            "{:<22} {:>8.1} {:>6} {:>6} {:>8} {:>7.2} {:>+8.1} {:>+8.1} {:>8.1} {:>8.1} {:>8.4} {:>8.4}",
            v.name, outcome.wall.as_secs_f64(), outcome.outer_evaluations, outcome.abandoned, outcome.inner_evaluations,
            ms_per_inner, m.stretch_pct, m.bend_pct, m.driven_mm, m.vertex_mm, m.iou_mean, m.iou_min
        );
        csv.push(format!(
            "{},{:.3},{},{},{},{:.4},{:.2},{:.2},{:.2},{:.2},{:.5},{:.5}",
            v.name,
            outcome.wall.as_secs_f64(),
            outcome.outer_evaluations,
            outcome.abandoned,
            outcome.inner_evaluations,
            ms_per_inner,
            m.stretch_pct,
            m.bend_pct,
            m.driven_mm,
            m.vertex_mm,
            m.iou_mean,
            m.iou_min
        ));
    }
    if let Some(path) = &args.csv {
        let mut f =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        writeln!(f, "{}", csv.join("\n")).with_context(|| format!("writing {}", path.display()))?;
    }
    println!(
        "ms/inn: wall time × threads per one-frame simulation (a look-ahead evaluation runs two)"
    );
    Ok(())
}

struct Accuracy {
    stretch_pct: f64,
    bend_pct: f64,
    driven_mm: f64,
    vertex_mm: f64,
    iou_mean: f64,
    iou_min: f64,
}

/// What generated a synthetic scene.
struct Truth<'a> {
    fabric: &'a Fabric,
    driven: &'a [Vec<Vec3>],
    positions: &'a [Vec<Vec3>],
    grid: &'a ClothGrid,
}

/// Accuracy of a fit against the truth. The fit's grid may differ from the truth's: its
/// vertices are compared with the true surface at the same (u, v).
fn measure(data: &SceneData, outcome: &FitOutcome, truth: &Truth) -> Result<Accuracy> {
    let (fabric, driven, truth_grid) = (truth.fabric, truth.driven, truth.grid);
    let truth = truth.positions;
    let pct = |a: f64, b: f64| 100.0 * (a / b - 1.0);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let driven_err: Vec<f64> = outcome
        .best
        .driven
        .iter()
        .zip(driven)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).norm()))
        .collect();
    let (grid, truth_grid) = (&data.scene.grid, truth_grid);
    let vertex_err: Vec<f64> = outcome
        .best
        .positions
        .iter()
        .zip(truth)
        .map(|(a, b)| {
            a.iter()
                .enumerate()
                .map(|(k, p)| {
                    let (u, v) = grid.uv(k);
                    (p - sample(truth_grid, b, u, v)).norm()
                })
                .sum::<f64>()
                / a.len() as f64
        })
        .collect();
    let mut scorer = FrameScorer::new(data);
    let mut ious = Vec::new();
    for (frame, positions) in outcome.best.positions.iter().enumerate() {
        for s in scorer.score(frame as u32, positions)? {
            if s.usage == CameraUse::Validate {
                ious.push(s.score.iou());
            }
        }
    }
    Ok(Accuracy {
        stretch_pct: pct(outcome.fabric.stretch, fabric.stretch),
        bend_pct: pct(outcome.fabric.bend, fabric.bend),
        driven_mm: 1e3 * mean(&driven_err),
        vertex_mm: 1e3 * mean(&vertex_err),
        iou_mean: mean(&ious),
        iou_min: ious.iter().copied().fold(1.0, f64::min),
    })
}

/// The true surface at texture coordinates (u, v): bilinear in its grid.
fn sample(grid: &ClothGrid, positions: &[Vec3], u: f64, v: f64) -> Vec3 {
    let fu = u.clamp(0.0, 1.0) * (grid.nu - 1) as f64;
    let fv = v.clamp(0.0, 1.0) * (grid.nv - 1) as f64;
    let (i, j) = (
        (fu as usize).min(grid.nu - 2),
        (fv as usize).min(grid.nv - 2),
    );
    let (a, b) = (fu - i as f64, fv - j as f64);
    let at = |i, j| positions[grid.index(i, j)];
    at(i, j) * ((1.0 - a) * (1.0 - b))
        + at(i + 1, j) * (a * (1.0 - b))
        + at(i, j + 1) * ((1.0 - a) * b)
        + at(i + 1, j + 1) * (a * b)
}

/// `--sweep`: the scene made once at the requested resolution with 4 substeps, then fitted with
/// every combination of simulation grid and substeps, so a user can pick an operating point.
fn run_sweep(args: &BenchFitArgs) -> Result<()> {
    let params = LiftCornerParams {
        resolution: args.resolution,
        frames: args.frames,
        ..LiftCornerParams::default()
    };
    let synth = lift_corner(&params).context("building the synthetic scene")?;
    let (observed, truth_positions) = synth
        .render(&Pose::default())
        .context("simulating the synthetic scene")?;
    let truth = Truth {
        fabric: &synth.fabric,
        driven: &synth.driven,
        positions: &truth_positions,
        grid: &synth.scene.grid,
    };
    let config = FitConfig {
        threads: args.threads as usize,
        outer: AppsConfig {
            max_evaluations: Some(args.max_evaluations),
            ..FitConfig::default().outer
        },
        ..FitConfig::default()
    };
    println!(
        "lift-corner made at {n}×{n} with 4 substeps, {} frames; fitted with {} threads, ≤ {} fabric candidates",
        args.frames,
        args.threads,
        args.max_evaluations,
        n = args.resolution
    );
    println!(
        "{:>6} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "grid", "substeps", "wall s", "stretch%", "bend%", "vert mm", "IoU avg", "IoU min"
    );
    let mut csv = vec!["resolution,substeps,wall_s,outer_evaluations,inner_evaluations,stretch_error_pct,bend_error_pct,driven_mm,vertex_mm,validation_iou_mean,validation_iou_min".to_string()];
    let mut series: Vec<Series> = Vec::new();
    for &substeps in &args.substeps {
        let mut points = Vec::new();
        for &n in &args.resolutions {
            let mut data = observed.clone();
            data.scene.grid = ClothGrid::new(
                n.max(2),
                n.max(2),
                synth.scene.grid.width,
                synth.scene.grid.height,
            );
            data.scene.sim.substeps = Substeps::Fixed(substeps.max(1));
            if args.estimate_pose {
                data.scene.initial = InitialPose::Estimate;
            }
            let outcome = fit(&data, &config, |_| {}, Arc::new(AtomicBool::new(false)))
                .with_context(|| format!("fit at {n}×{n}, {substeps} substeps"))?;
            let m = measure(&data, &outcome, &truth)?;
            let wall = outcome.wall.as_secs_f64();
            println!(
                "{:>6} {:>9} {:>8.1} {:>+8.1} {:>+8.1} {:>8.1} {:>8.4} {:>8.4}",
                format!("{n}×{n}"),
                substeps,
                wall,
                m.stretch_pct,
                m.bend_pct,
                m.vertex_mm,
                m.iou_mean,
                m.iou_min
            );
            csv.push(format!(
                "{n},{substeps},{wall:.3},{},{},{:.2},{:.2},{:.2},{:.2},{:.5},{:.5}",
                outcome.outer_evaluations,
                outcome.inner_evaluations,
                m.stretch_pct,
                m.bend_pct,
                m.driven_mm,
                m.vertex_mm,
                m.iou_mean,
                m.iou_min
            ));
            points.push((wall, m.iou_mean));
        }
        series.push(Series {
            name: format!("{substeps} substeps (grids {:?})", args.resolutions),
            points,
        });
    }
    if let Some(path) = &args.csv {
        let mut f =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        writeln!(f, "{}", csv.join("\n")).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.plot {
        line_plot(
            path,
            "Fit: run time against accuracy",
            "wall time (s)",
            "validation IoU, mean",
            &series,
        )?;
    }
    Ok(())
}
