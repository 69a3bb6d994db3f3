//! `clothfit bench fit`: the two-layer fit on a synthetic scene, timed with each of its savings
//! switched on and off, and scored against the truth.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use clothfit_cloth::dynamics::Substeps;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{ClothGrid, Fabric, Pose};
use clothfit_cloth::pipeline::FrameScorer;
use clothfit_cloth::scene::{CameraUse, InitialPose, PrintSettings, SceneData, SilhouettePull};
use clothfit_cloth::synth::{lift_corner, LiftCornerParams, SynthScene};
use clothfit_coordinator::apps::AppsConfig;
use clothfit_coordinator::fit::{fit_local, FitConfig, FitOutcome, InnerConfig};

use super::synth::prints_in_memory;
use crate::accuracy::{driven_errors, mean, percent_error, vertex_error};
use crate::args::BenchFitArgs;
use crate::plots::{line_plot, Series};

/// One measured configuration.
struct Variant {
    name: &'static str,
    config: FitConfig,
    /// Fit the scene with this `[silhouette_pull]` instead of its own.
    pull: Option<SilhouettePull>,
    /// Fit the scene with the fit cameras' prints, as `clothfit synth` writes them, and a
    /// `[print]` of the suggested weight.
    print: bool,
}

/// The silhouette pull's rate in the "silhouette pull" variant, 1/s²: the rate the README's
/// comparison on the 20×20 clip measures.
const SILHOUETTE_PULL_RATE: f64 = 1600.0;

/// The weight of the driven points' squared acceleration in the "smoothness" variants: the
/// weight the README's comparison over five seeds measures.
const SMOOTHNESS: f64 = 10.0;

/// The synthetic scene both modes fit, rendered in memory, and the settings they start from.
struct Setup {
    synth: SynthScene,
    /// The seed of the scene's motion and of its print's dots.
    seed: u64,
    data: SceneData,
    truth_positions: Vec<Vec<Vec3>>,
    config: FitConfig,
}

impl Setup {
    fn new(args: &BenchFitArgs) -> Result<Setup> {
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
        let config = fit_config(args.threads, args.max_evaluations);
        Ok(Setup {
            seed: params.seed,
            synth,
            data,
            truth_positions,
            config,
        })
    }

    /// The scene with the fit cameras' prints and a `[print]` of the suggested weight.
    fn printed(&self) -> Result<SceneData> {
        let mut data = self.data.clone();
        let prints = prints_in_memory(&data.scene, &self.truth_positions, &data.masks, self.seed)
            .context("printing the synthetic scene")?;
        data.prints = Some(prints);
        data.scene.print = Some(PrintSettings {
            masks: "prints".into(),
            weight: PrintSettings::SUGGESTED_WEIGHT,
        });
        Ok(data)
    }

    fn truth(&self) -> Truth<'_> {
        Truth {
            fabric: &self.synth.fabric,
            driven: &self.synth.driven,
            positions: &self.truth_positions,
            grid: &self.synth.scene.grid,
        }
    }
}

/// The default fit on `threads` threads with at most `max_evaluations` fabric candidates.
pub(crate) fn fit_config(threads: u32, max_evaluations: u64) -> FitConfig {
    FitConfig {
        threads: threads as usize,
        outer: AppsConfig {
            max_evaluations: Some(max_evaluations),
            ..FitConfig::default().outer
        },
        ..FitConfig::default()
    }
}

/// Writes CSV lines to `path`, when one is given.
pub(crate) fn write_csv(path: Option<&Path>, lines: &[String]) -> Result<()> {
    let Some(path) = path else { return Ok(()) };
    let mut f =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    writeln!(f, "{}", lines.join("\n")).with_context(|| format!("writing {}", path.display()))
}

pub fn run_fit(args: &BenchFitArgs) -> Result<()> {
    if args.sweep {
        return run_sweep(args);
    }
    let setup = Setup::new(args)?;
    let (data, base) = (&setup.data, &setup.config);
    let smooth = InnerConfig {
        smoothness: SMOOTHNESS,
        ..base.inner.clone()
    };
    let variants = [
        Variant {
            name: "default",
            config: base.clone(),
            pull: None,
            print: false,
        },
        Variant {
            name: "no early abandonment",
            config: FitConfig {
                early_abandon: false,
                ..base.clone()
            },
            pull: None,
            print: false,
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
            pull: None,
            print: false,
        },
        Variant {
            name: "no cache",
            config: FitConfig {
                outer: AppsConfig {
                    cache: false,
                    ..base.outer.clone()
                },
                inner: InnerConfig {
                    cache: false,
                    ..base.inner.clone()
                },
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "no memo",
            config: FitConfig {
                inner: InnerConfig {
                    memo: false,
                    ..base.inner.clone()
                },
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "adaptive step",
            config: FitConfig {
                inner: InnerConfig {
                    adaptive_step: true,
                    ..base.inner.clone()
                },
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "complete waves",
            config: FitConfig {
                inner: InnerConfig {
                    wave: None,
                    ..base.inner.clone()
                },
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "no guide",
            config: FitConfig {
                guide: false,
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "no continuation",
            config: FitConfig {
                continuation: None,
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "no look-ahead",
            config: FitConfig {
                inner: InnerConfig {
                    lookahead: 0.0,
                    ..base.inner.clone()
                },
                lookaheads: vec![0.0],
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "one look-ahead",
            config: FitConfig {
                lookaheads: vec![base.inner.lookahead],
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "half-resolution search",
            config: FitConfig {
                search_resolution: u32::try_from(args.resolution.div_ceil(2).max(2)).ok(),
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "4 mm search tolerance",
            config: FitConfig {
                search_tolerance: Some(0.004),
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "rescue",
            config: FitConfig {
                rescue: true,
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "smoothness",
            config: FitConfig {
                inner: smooth.clone(),
                result_smoothness: Vec::new(),
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "smoothed final fits",
            config: FitConfig {
                inner: smooth,
                search_smoothness: Some(0.0),
                result_smoothness: Vec::new(),
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "final fits unsmoothed",
            config: FitConfig {
                result_smoothness: Vec::new(),
                ..base.clone()
            },
            pull: None,
            print: false,
        },
        Variant {
            name: "silhouette pull",
            config: base.clone(),
            pull: Some(SilhouettePull {
                rate: SILHOUETTE_PULL_RATE,
                reach: SilhouettePull::DEFAULT_REACH,
            }),
            print: false,
        },
        Variant {
            name: "print",
            config: base.clone(),
            pull: None,
            print: true,
        },
        Variant {
            name: "print in the search",
            config: FitConfig {
                print_search: true,
                ..base.clone()
            },
            pull: None,
            print: true,
        },
    ];
    if let Some(unknown) = (args.variants.iter()).find(|n| !variants.iter().any(|v| v.name == **n))
    {
        let names: Vec<&str> = variants.iter().map(|v| v.name).collect();
        bail!(
            "--variants: no variant {unknown:?}; they are {}",
            names.join(", ")
        );
    }
    let selected: Vec<&Variant> = if args.quick {
        variants.iter().take(1).collect()
    } else {
        (variants.iter())
            .filter(|v| args.variants.is_empty() || args.variants.iter().any(|n| n == v.name))
            .collect()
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
    let printed = match selected.iter().any(|v| v.print) {
        true => Some(setup.printed()?),
        false => None,
    };
    for v in selected {
        let data = match &printed {
            Some(printed) if v.print => printed,
            _ => data,
        };
        let pulled;
        let data = match v.pull {
            Some(pull) => {
                let mut d = data.clone();
                d.scene.silhouette_pull = Some(pull);
                pulled = d;
                &pulled
            }
            None => data,
        };
        let outcome = fit_local(data, &v.config, |_| {}, Arc::new(AtomicBool::new(false)))
            .with_context(|| format!("fit `{}`", v.name))?;
        let m = measure(data, &outcome, &setup.truth())?;
        let ms_per_inner = 1e3 * outcome.wall.as_secs_f64() * args.threads as f64
            / outcome.inner_evaluations.max(1) as f64;
        println!(
            "{:<22} {:>8.1} {:>6} {:>6} {:>8} {:>7.2} {:>+8.1} {:>+8.1} {:>8.1} {:>8.1} {:>8.4} {:>8.4}",
            v.name, outcome.wall.as_secs_f64(), outcome.outer_evaluations, outcome.abandoned, outcome.inner_evaluations,
            ms_per_inner, m.stretch_pct, m.bend_pct, m.driven_mm, m.vertex_mm, m.iou_mean, m.iou_min
        );
        csv.push(format!(
            "{},{:.3},{},{},{},{:.4},{}",
            v.name,
            outcome.wall.as_secs_f64(),
            outcome.outer_evaluations,
            outcome.abandoned,
            outcome.inner_evaluations,
            ms_per_inner,
            m.csv_fields()
        ));
    }
    write_csv(args.csv.as_deref(), &csv)?;
    println!("ms/inn: wall time × threads per one-frame simulation, look-ahead frames included");
    Ok(())
}

pub(crate) struct Accuracy {
    pub stretch_pct: f64,
    pub bend_pct: f64,
    pub driven_mm: f64,
    pub vertex_mm: f64,
    pub iou_mean: f64,
    pub iou_min: f64,
}

impl Accuracy {
    /// The CSV fields `stretch_error_pct,bend_error_pct,driven_mm,vertex_mm,
    /// validation_iou_mean,validation_iou_min`.
    fn csv_fields(&self) -> String {
        format!(
            "{:.2},{:.2},{:.2},{:.2},{:.5},{:.5}",
            self.stretch_pct,
            self.bend_pct,
            self.driven_mm,
            self.vertex_mm,
            self.iou_mean,
            self.iou_min
        )
    }
}

/// What generated a synthetic scene.
pub(crate) struct Truth<'a> {
    pub fabric: &'a Fabric,
    pub driven: &'a [Vec<Vec3>],
    pub positions: &'a [Vec<Vec3>],
    pub grid: &'a ClothGrid,
}

/// Accuracy of a fit against the truth. The fit's grid may differ from the truth's: its
/// vertices are compared with the true surface at the same (u, v).
pub(crate) fn measure(data: &SceneData, outcome: &FitOutcome, truth: &Truth) -> Result<Accuracy> {
    let driven_err = driven_errors(&outcome.best.driven, truth.driven);
    let vertex_err: Vec<f64> = outcome
        .best
        .positions
        .iter()
        .zip(truth.positions)
        .map(|(found, true_positions)| {
            vertex_error(&data.scene.grid, found, truth.grid, true_positions)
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
        stretch_pct: percent_error(outcome.fabric.stretch, truth.fabric.stretch),
        bend_pct: percent_error(outcome.fabric.bend, truth.fabric.bend),
        driven_mm: 1e3 * mean(&driven_err),
        vertex_mm: 1e3 * mean(&vertex_err),
        iou_mean: mean(&ious),
        iou_min: ious.iter().copied().fold(1.0, f64::min),
    })
}

/// `--sweep`: the scene made once at the requested resolution with the preset's substeps, then
/// fitted with every combination of simulation grid, substeps, linear-solver tolerance and
/// frame-search tolerance, so a user can pick an operating point.
fn run_sweep(args: &BenchFitArgs) -> Result<()> {
    let setup = Setup::new(args)?;
    let (truth, grid) = (setup.truth(), &setup.synth.scene.grid);
    println!(
        "lift-corner made at {n}×{n} with {} substeps, {} frames; fitted with {} threads, ≤ {} fabric candidates",
        match setup.synth.scene.sim.substeps {
            Substeps::Fixed(n) => n.to_string(),
            Substeps::Adaptive { .. } => "adaptive".to_string(),
        },
        args.frames,
        args.threads,
        args.max_evaluations,
        n = args.resolution
    );
    println!(
        "{:>6} {:>9} {:>7} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "grid",
        "substeps",
        "CG tol",
        "tol mm",
        "wall s",
        "stretch%",
        "bend%",
        "vert mm",
        "IoU avg",
        "IoU min"
    );
    let mut csv = vec!["resolution,substeps,wall_s,outer_evaluations,inner_evaluations,stretch_error_pct,bend_error_pct,driven_mm,vertex_mm,validation_iou_mean,validation_iou_min,frame_tolerance_mm,cg_tolerance".to_string()];
    let (mut iou, mut vertex) = (Vec::new(), Vec::new());
    for &substeps in &args.substeps {
        for &cg_tolerance in &args.cg_tolerances {
            for &tolerance_mm in &args.frame_tolerances_mm {
                let mut config = setup.config.clone();
                config.inner.tolerance = tolerance_mm * 1e-3;
                let (mut iou_points, mut vertex_points) = (Vec::new(), Vec::new());
                for &n in &args.resolutions {
                    // Setup already applied --estimate-pose to the scene.
                    let mut data = setup.data.clone();
                    data.scene.grid = ClothGrid::new(n.max(2), n.max(2), grid.width, grid.height);
                    data.scene.sim.substeps = Substeps::Fixed(substeps.max(1));
                    data.scene.sim.cg_tolerance = cg_tolerance;
                    let outcome =
                        fit_local(&data, &config, |_| {}, Arc::new(AtomicBool::new(false)))
                            .with_context(|| {
                                format!(
                                    "fit at {n}×{n}, {substeps} substeps, CG tolerance \
                                     {cg_tolerance:e}, {tolerance_mm} mm"
                                )
                            })?;
                    let m = measure(&data, &outcome, &truth)?;
                    let wall = outcome.wall.as_secs_f64();
                    println!(
                        "{:>6} {:>9} {:>7.0e} {:>7} {:>8.1} {:>+8.1} {:>+8.1} {:>8.1} {:>8.4} {:>8.4}",
                        format!("{n}×{n}"),
                        substeps,
                        cg_tolerance,
                        tolerance_mm,
                        wall,
                        m.stretch_pct,
                        m.bend_pct,
                        m.vertex_mm,
                        m.iou_mean,
                        m.iou_min
                    );
                    csv.push(format!(
                        "{n},{substeps},{wall:.3},{},{},{},{tolerance_mm},{cg_tolerance:e}",
                        outcome.outer_evaluations,
                        outcome.inner_evaluations,
                        m.csv_fields()
                    ));
                    iou_points.push((wall, m.iou_mean));
                    vertex_points.push((wall, m.vertex_mm));
                }
                let name = format!(
                    "{substeps} substeps, CG {cg_tolerance:e}, {tolerance_mm} mm (grids {:?})",
                    args.resolutions
                );
                iou.push(Series {
                    name: name.clone(),
                    points: iou_points,
                });
                vertex.push(Series {
                    name,
                    points: vertex_points,
                });
            }
        }
    }
    write_csv(args.csv.as_deref(), &csv)?;
    let title = "Fit: run time against accuracy";
    if let Some(path) = &args.plot {
        line_plot(path, title, "wall time (s)", "validation IoU, mean", &iou)?;
    }
    if let Some(path) = &args.plot_vertex {
        let y = "mean vertex distance to the truth (mm)";
        line_plot(path, title, "wall time (s)", y, &vertex)?;
    }
    Ok(())
}
