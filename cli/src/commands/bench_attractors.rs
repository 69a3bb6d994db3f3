//! `clothfit bench attractors`: how attraction springs from each tracker change a fit, over
//! stiffnesses spanning several decades and for each law: the residual silhouette error
//! against the no-attractor fit, and the geometry against the truth (which shows whether strong
//! attractors distort the cloth where the silhouettes cannot see it).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use clothfit_cloth::dynamics::{AttractionLaw, Attractor};
use clothfit_cloth::io::{read_obj, read_truth_driven, read_truth_fabric};
use clothfit_cloth::scene::{SceneData, TrackingSettings};
use clothfit_cloth::tracks::{read_tracks, write_tracks, AttractorSettings, Tracks};
use clothfit_coordinator::fit::{fit_local, FitConfig, FitOutcome};
use clothfit_tracking::{track, Footage, Method, TrackerParams};

use super::bench::{fit_config, measure, Accuracy, Truth};
use crate::args::BenchAttractorsArgs;
use crate::output::mesh_path;
use crate::plots::{line_plot, Series};

/// One fit of the sweep.
struct Point {
    method: Option<Method>,
    law: AttractionLaw,
    stiffness: f64,
    residual: f64,
    accuracy: Accuracy,
    wall_s: f64,
    failure: Option<String>,
}

pub fn run(args: &BenchAttractorsArgs) -> Result<()> {
    let methods: Vec<Method> = args
        .methods
        .iter()
        .map(|m| m.parse().map_err(|e| anyhow::anyhow!("--methods: {e}")))
        .collect::<Result<_>>()?;
    let laws: Vec<AttractionLaw> = args
        .laws
        .iter()
        .map(|l| parse_law(l))
        .collect::<Result<_>>()?;
    if let Some(k) = args
        .stiffness
        .iter()
        .find(|k| !(k.is_finite() && **k > 0.0))
    {
        bail!("--stiffness: {k} is not a positive number");
    }
    if args.max_force.is_nan() || args.max_force <= 0.0 {
        bail!("--max-force: {} is not > 0", args.max_force);
    }
    let mut data = crate::scene_input::load(&args.scene)?;
    data.scene.frames = data.scene.frames.min(args.frames);
    let frames = data.scene.frames;
    let truth_dir = args.scene.join("truth");
    let fabric = read_truth_fabric(&truth_dir.join("fabric.toml"))?;
    let driven = read_truth_driven(&truth_dir.join("driven.csv"))?;
    let positions = (0..frames)
        .map(|f| Ok(read_obj(&mesh_path(&truth_dir, f))?.0))
        .collect::<Result<Vec<_>>>()?;
    let truth = Truth {
        fabric: &fabric,
        driven: &driven,
        positions: &positions,
        grid: &data.scene.grid,
    };
    let config = fit_config(args.threads, args.max_evaluations);
    let tracks = tracks_of(&args.scene, &data, &methods)?;

    println!(
        "{} frames, {} fabric candidate(s) per fit, attractors capped at {} N, {} fits",
        frames,
        args.max_evaluations,
        args.max_force,
        1 + methods.len() * laws.len() * args.stiffness.len()
    );
    println!(
        "{:<16} {:<15} {:>9} {:>10} {:>8} {:>8} {:>8} {:>8} {:>7}",
        "method", "law", "k", "residual", "vs none", "vert mm", "IoU avg", "IoU min", "wall s"
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    data.scene.tracking = None;
    data.tracks = None;
    let baseline = fit_point(&data, &config, &truth, None, AttractionLaw::Linear, 0.0)?;
    print_point(&baseline, baseline.residual);
    let mut points = Vec::new();
    for (method, method_tracks) in methods.iter().zip(&tracks) {
        for &law in &laws {
            for &stiffness in &args.stiffness {
                data.scene.tracking = Some(TrackingSettings {
                    tracks: PathBuf::from(format!("tracks/{method}.json")),
                    attractor: AttractorSettings {
                        law,
                        stiffness,
                        softening: Attractor::DEFAULT_SOFTENING,
                        max_force: args.max_force,
                    },
                    score: 0.0,
                });
                data.tracks = Some(method_tracks.clone());
                let point = fit_point(&data, &config, &truth, Some(*method), law, stiffness)?;
                print_point(&point, baseline.residual);
                points.push(point);
                // Written after every fit, so that a long sweep stopped early keeps its table.
                write_csv(
                    &args.out.join("attractors.csv"),
                    &baseline,
                    &points,
                    args.max_force,
                )?;
                write_plots(&args.out, &baseline, &points)?;
            }
        }
    }
    let diverged = points.iter().filter(|p| p.failure.is_some()).count();
    println!(
        "{diverged} of {} attracted fits diverged; attractors.csv and plots/ in {}",
        points.len(),
        args.out.display()
    );
    Ok(())
}

fn parse_law(name: &str) -> Result<AttractionLaw> {
    Ok(match name {
        "linear" => AttractionLaw::Linear,
        "reciprocal" => AttractionLaw::Reciprocal,
        "inverse-square" => AttractionLaw::InverseSquare,
        other => bail!("--laws: unknown law `{other}` (linear, reciprocal, inverse-square)"),
    })
}

fn law_name(law: AttractionLaw) -> &'static str {
    match law {
        AttractionLaw::Linear => "linear",
        AttractionLaw::Reciprocal => "reciprocal",
        AttractionLaw::InverseSquare => "inverse-square",
    }
}

/// Each method's tracks: the scene's `tracks/<method>.json`, tracked and written first when
/// missing, so that a sweep tracks a scene once.
fn tracks_of(dir: &Path, data: &SceneData, methods: &[Method]) -> Result<Vec<Tracks>> {
    let mut footage: Option<Footage> = None;
    methods
        .iter()
        .map(|&method| {
            let path = dir.join("tracks").join(format!("{method}.json"));
            if path.is_file() {
                return Ok(read_tracks(&path)?);
            }
            let params = TrackerParams::default();
            let footage = match &mut footage {
                Some(f) => f,
                None => footage.insert(Footage::new(dir, data, params.max_features)?),
            };
            let run = track(footage, method, &params)
                .with_context(|| format!("tracking with {method}"))?;
            write_tracks(&path, &run.tracks)?;
            Ok(run.tracks)
        })
        .collect()
}

fn fit_point(
    data: &SceneData,
    config: &FitConfig,
    truth: &Truth,
    method: Option<Method>,
    law: AttractionLaw,
    stiffness: f64,
) -> Result<Point> {
    let start = std::time::Instant::now();
    let outcome: FitOutcome =
        match fit_local(data, config, |_| {}, Arc::new(AtomicBool::new(false))) {
            Ok(outcome) => outcome,
            // A simulation that diverges is a finding of the sweep, not the end of it.
            Err(e) if method.is_some() => {
                return Ok(Point {
                    method,
                    law,
                    stiffness,
                    residual: f64::NAN,
                    accuracy: Accuracy {
                        stretch_pct: f64::NAN,
                        bend_pct: f64::NAN,
                        driven_mm: f64::NAN,
                        vertex_mm: f64::NAN,
                        iou_mean: f64::NAN,
                        iou_min: f64::NAN,
                    },
                    wall_s: start.elapsed().as_secs_f64(),
                    failure: Some(e.to_string()),
                })
            }
            Err(e) => return Err(e).context("the fit without attractors"),
        };
    Ok(Point {
        method,
        law,
        stiffness,
        residual: outcome.best.total_error,
        accuracy: measure(data, &outcome, truth)?,
        wall_s: outcome.wall.as_secs_f64(),
        failure: outcome.best.failure.clone(),
    })
}

impl Point {
    /// The tracking method, or `none` for the fit without attractors.
    fn method_name(&self) -> String {
        self.method.map_or("none".to_string(), |m| m.to_string())
    }

    /// The law's name; `None` for the fit without attractors, which has none.
    fn law_name(&self) -> Option<&'static str> {
        self.method.map(|_| law_name(self.law))
    }
}

fn print_point(p: &Point, baseline: f64) {
    println!(
        "{:<16} {:<15} {:>9} {:>10.4} {:>8.3} {:>8.1} {:>8.4} {:>8.4} {:>7.1}{}",
        p.method_name(),
        p.law_name().unwrap_or("-"),
        p.stiffness,
        p.residual,
        p.residual / baseline,
        p.accuracy.vertex_mm,
        p.accuracy.iou_mean,
        p.accuracy.iou_min,
        p.wall_s,
        p.failure
            .as_ref()
            .map(|f| format!("  DIVERGED: {f}"))
            .unwrap_or_default()
    );
}

/// The sweep's table; `max_force` is the attractors' cap, N (empty for the unattracted fit).
fn write_csv(path: &Path, baseline: &Point, points: &[Point], max_force: f64) -> Result<()> {
    let mut csv = String::from(
        "method,law,stiffness,residual,residual_vs_none,vertex_mm,driven_mm,validation_iou_mean,validation_iou_min,wall_s,diverged,max_force\n",
    );
    for p in std::iter::once(baseline).chain(points) {
        let cap = p.method.map(|_| max_force.to_string()).unwrap_or_default();
        let _ = writeln!(
            csv,
            "{},{},{},{:.6},{:.5},{:.3},{:.3},{:.5},{:.5},{:.2},{},{}",
            p.method_name(),
            p.law_name().unwrap_or(""),
            p.stiffness,
            p.residual,
            p.residual / baseline.residual,
            p.accuracy.vertex_mm,
            p.accuracy.driven_mm,
            p.accuracy.iou_mean,
            p.accuracy.iou_min,
            p.wall_s,
            p.failure.is_some(),
            cap
        );
    }
    std::fs::write(path, csv).with_context(|| format!("writing {}", path.display()))
}

/// `plots/attractors_residual.png` and `plots/attractors_vertex.png`: one line per method and
/// law against log₁₀ k, and the no-attractor fit as a flat line.
fn write_plots(out: &Path, baseline: &Point, points: &[Point]) -> Result<()> {
    let xs: Vec<f64> = points.iter().map(|p| libm::log10(p.stiffness)).collect();
    let (lo, hi) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let lines = |value: &dyn Fn(&Point) -> f64, none: f64| {
        let mut series: Vec<Series> = Vec::new();
        for p in points.iter().filter(|p| p.failure.is_none()) {
            let name = format!("{} {}", p.method_name(), law_name(p.law));
            let point = (libm::log10(p.stiffness), value(p));
            match series.iter_mut().find(|s| s.name == name) {
                Some(s) => s.points.push(point),
                None => series.push(Series {
                    name,
                    points: vec![point],
                }),
            }
        }
        series.push(Series {
            name: "no attractors".into(),
            points: vec![(lo, none), (hi, none)],
        });
        series
    };
    let plots = out.join("plots");
    line_plot(
        &plots.join("attractors_residual.png"),
        "Residual silhouette error with attractors / without",
        "log10 stiffness k",
        "residual / no-attractor residual",
        &lines(&|p| p.residual / baseline.residual, 1.0),
    )?;
    line_plot(
        &plots.join("attractors_vertex.png"),
        "Mean vertex error against the truth",
        "log10 stiffness k",
        "vertex error, mm",
        &lines(&|p| p.accuracy.vertex_mm, baseline.accuracy.vertex_mm),
    )
}
