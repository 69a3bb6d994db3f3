//! `clothfit track`: runs the trackers over a scene's footage and reports what each tracked.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use clothfit_cloth::tracks::write_tracks;
use clothfit_tracking::{
    frame_quality, track, Footage, FrameQuality, Method, TrackerParams, TruthMeshes,
};

use crate::args::TrackArgs;
use crate::plots::{line_plot, Series};

/// One method's run, for the report.
struct MethodReport {
    method: Method,
    quality: Vec<FrameQuality>,
    seconds: f64,
}

pub fn run(args: &TrackArgs) -> Result<()> {
    let methods = parse_methods(&args.method)?;
    let mut data = crate::scene_input::load(&args.scene)?;
    if let Some(n) = args.frames {
        anyhow::ensure!(
            n >= 2,
            "--frames must be at least 2 (tracking needs motion)"
        );
        data.scene.frames = data.scene.frames.min(n);
    }
    let frames = data.scene.frames;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.scene.join("tracks"));
    let params = TrackerParams {
        ratio: args.ratio,
        max_motion_px: args.max_motion_px,
        ..TrackerParams::default()
    };
    let mut footage = Footage::new(&args.scene, &data, params.max_features)?;
    anyhow::ensure!(
        !footage.cameras.is_empty(),
        "{}: no fit camera to track in",
        args.scene.display()
    );
    let truth = TruthMeshes::read(&args.scene, frames)?;
    let cameras: Vec<_> = footage.cameras.iter().map(|c| c.camera.clone()).collect();
    let mut reports = Vec::new();
    for method in methods {
        let start = Instant::now();
        let run = track(&mut footage, method, &params)
            .with_context(|| format!("tracking with {method}"))?;
        let seconds = start.elapsed().as_secs_f64();
        write_tracks(&out.join(format!("{method}.json")), &run.tracks)?;
        let quality = frame_quality(&run, &cameras, truth.as_ref());
        reports.push(MethodReport {
            method,
            quality,
            seconds,
        });
    }
    write_report(&out, &reports)?;
    write_plots(&out, &reports)?;
    print_summary(&reports, truth.is_some());
    println!("tracks, report.csv and plots/ in {}", out.display());
    Ok(())
}

fn parse_methods(names: &[String]) -> Result<Vec<Method>> {
    if names.iter().any(|n| n == "all") {
        return Ok(Method::ALL.to_vec());
    }
    names
        .iter()
        .map(|n| {
            n.parse::<Method>()
                .map_err(|e| anyhow::anyhow!("--method: {e}"))
        })
        .collect()
}

fn write_report(out: &Path, reports: &[MethodReport]) -> Result<()> {
    let mut csv = String::from(
        "method,frame,observations,median_reprojection_px,median_marker_mm,outliers\n",
    );
    let opt = |v: Option<f64>| v.map(|v| format!("{v:.4}")).unwrap_or_default();
    for r in reports {
        for (f, q) in r.quality.iter().enumerate() {
            let _ = writeln!(
                csv,
                "{},{f},{},{},{},{}",
                r.method,
                q.observations,
                opt(q.reprojection_px),
                opt(q.marker_mm),
                opt(q.outliers)
            );
        }
    }
    let path = out.join("report.csv");
    std::fs::write(&path, csv).with_context(|| format!("writing {}", path.display()))
}

fn write_plots(out: &Path, reports: &[MethodReport]) -> Result<()> {
    let series = |value: &dyn Fn(&FrameQuality) -> Option<f64>,
                  keep: &dyn Fn(Method) -> bool|
     -> Vec<Series> {
        reports
            .iter()
            .filter(|r| keep(r.method))
            .map(|r| Series {
                name: r.method.to_string(),
                points: r
                    .quality
                    .iter()
                    .enumerate()
                    .skip(1)
                    .filter_map(|(f, q)| value(q).map(|v| (f as f64, v)))
                    .collect(),
            })
            .collect()
    };
    let plots = out.join("plots");
    line_plot(
        &plots.join("tracked.png"),
        "Features (2-D methods) and markers tracked per frame",
        "frame",
        "tracked",
        &series(&|q| Some(q.observations as f64), &|_| true),
    )?;
    let error_px = series(&|q| q.reprojection_px, &|m| m != Method::Markers);
    if error_px.iter().any(|s| !s.points.is_empty()) {
        line_plot(
            &plots.join("tracked_error_px.png"),
            "Median image error of tracked features against the truth",
            "frame",
            "median reprojection error, px",
            &error_px,
        )?;
    }
    let error_mm = series(&|q| q.marker_mm, &|m| m == Method::Markers);
    if error_mm.iter().any(|s| !s.points.is_empty()) {
        line_plot(
            &plots.join("tracked_error_mm.png"),
            "Median 3-D marker error against the truth",
            "frame",
            "median marker error, mm",
            &error_mm,
        )?;
    }
    Ok(())
}

fn print_summary(reports: &[MethodReport], with_truth: bool) {
    println!(
        "{:<16} {:>10} {:>10} {:>10} {:>9} {:>8}",
        "method", "per frame", "median px", "median mm", "outliers", "seconds"
    );
    for r in reports {
        let frames = r.quality.len().saturating_sub(1).max(1) as f64;
        let per_frame = r.quality.iter().map(|q| q.observations).sum::<usize>() as f64 / frames;
        let mean = |value: &dyn Fn(&FrameQuality) -> Option<f64>| {
            let v: Vec<f64> = r.quality.iter().filter_map(value).collect();
            match (with_truth, v.is_empty()) {
                (true, false) => format!("{:.2}", v.iter().sum::<f64>() / v.len() as f64),
                _ => "-".into(),
            }
        };
        println!(
            "{:<16} {:>10.1} {:>10} {:>10} {:>9} {:>8.1}",
            r.method.to_string(),
            per_frame,
            mean(&|q| q.reprojection_px),
            mean(&|q| q.marker_mm),
            mean(&|q| q.outliers),
            r.seconds
        );
    }
}
