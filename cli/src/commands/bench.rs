//! `clothfit bench fit`: the two-layer fit on a synthetic scene, timed with each of its savings
//! switched on and off, and scored against the truth.

use std::io::Write;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::{Context, Result};
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::FrameScorer;
use clothfit_cloth::scene::{CameraUse, InitialPose, SceneData};
use clothfit_cloth::synth::{lift_corner, LiftCornerParams};
use clothfit_coordinator::apps::AppsConfig;
use clothfit_coordinator::fit::{fit, FitConfig, FitOutcome, InnerConfig};

use crate::args::BenchFitArgs;

/// One measured configuration.
struct Variant {
    name: &'static str,
    config: FitConfig,
}

pub fn run_fit(args: &BenchFitArgs) -> Result<()> {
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
        let m = measure(
            &data,
            &outcome,
            &synth.fabric,
            &synth.driven,
            &truth_positions,
        )?;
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

fn measure(
    data: &SceneData,
    outcome: &FitOutcome,
    fabric: &Fabric,
    driven: &[Vec<Vec3>],
    truth: &[Vec<Vec3>],
) -> Result<Accuracy> {
    let pct = |a: f64, b: f64| 100.0 * (a / b - 1.0);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let driven_err: Vec<f64> = outcome
        .best
        .driven
        .iter()
        .zip(driven)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).norm()))
        .collect();
    let vertex_err: Vec<f64> = outcome
        .best
        .positions
        .iter()
        .zip(truth)
        .map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).norm()).sum::<f64>() / a.len() as f64)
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
