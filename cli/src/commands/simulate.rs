//! `clothfit simulate`: a forward run with given fabric and driven motion, scored per camera.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clothfit_cloth::io::{load_scene, mask_path, read_truth_driven, write_mask_png, write_obj};
use clothfit_cloth::math::Vec3;
use clothfit_cloth::pipeline::{fit_error, simulate_frames, FrameScorer};
use clothfit_cloth::scene::{CameraScore, FrameResult, InitialPose, RunResult, SceneData};
use tracing::info;

use crate::args::SimulateArgs;
use crate::fabric_spec;
use crate::output::{mesh_path, overlay_path, write_overlay, write_result};

pub fn run(args: &SimulateArgs) -> Result<()> {
    let started = Instant::now();
    let data = load_scene(&args.scene)?;
    let scene = &data.scene;
    let fabric = fabric_spec::resolve(args.fabric.as_deref(), &scene.fabric, &args.scene)?;
    let driven = driven_motion(args.driven.as_deref(), &data, &args.scene)?;
    let InitialPose::Known(pose) = scene.initial else {
        bail!(
            "{}: cloth.initial = \"estimate\": simulate needs a known pose (cloth.origin, cloth.yaw_deg)",
            args.scene.join("scene.toml").display()
        );
    };
    let frames = simulate_frames(scene, &fabric, &pose, &driven).context("simulating")?;
    let mut scorer = FrameScorer::new(&data);
    let uvs: Vec<_> = (0..scene.grid.len()).map(|i| scene.grid.uv(i)).collect();
    let out = &args.out;
    let mut results = Vec::with_capacity(frames.len());
    for (frame, positions) in frames.iter().enumerate() {
        let frame = frame as u32;
        let scores = scorer.score(frame, positions)?;
        let mut cameras = BTreeMap::new();
        for (c, (camera, s)) in scene.cameras.iter().zip(&scores).enumerate() {
            let simulated = scorer.render(c, positions);
            let observed = scorer.observations().observed(c, frame).mask();
            write_overlay(
                &overlay_path(out, &camera.name, frame),
                observed,
                &simulated,
            )?;
            write_mask_png(&mask_path(out, &camera.name, frame), &simulated)?;
            cameras.insert(
                camera.name.clone(),
                CameraScore {
                    xor: s.normalised_xor,
                    iou: s.score.iou(),
                    usage: s.usage,
                },
            );
        }
        write_obj(
            &mesh_path(out, frame),
            positions,
            Some(&uvs),
            scorer.triangles(),
        )?;
        results.push(FrameResult {
            frame,
            driven: driven[frame as usize]
                .iter()
                .map(|p| [p.x, p.y, p.z])
                .collect(),
            error: fit_error(&scores),
            cameras,
        });
    }
    let result = RunResult {
        scene: scene.name.clone(),
        fabric,
        initial_pose: pose,
        total_error: results.iter().map(|f| f.error).sum(),
        frames: results,
        evaluations: 1,
        wall_seconds: started.elapsed().as_secs_f64(),
        workers: 1,
    };
    write_result(out, &result)?;
    info!(out = %out.display(), total_error = result.total_error, "simulation written");
    print_summary(&result);
    Ok(())
}

/// Driven positions `[frame][point]` for every frame of the scene.
fn driven_motion(spec: Option<&str>, data: &SceneData, scene_dir: &Path) -> Result<Vec<Vec<Vec3>>> {
    let scene = &data.scene;
    let (frames, source) = match spec {
        Some("truth") => {
            let path = scene_dir.join("truth/driven.csv");
            (read_truth_driven(&path)?, path.display().to_string())
        }
        Some(csv) => (read_truth_driven(Path::new(csv))?, csv.to_string()),
        None => {
            let mut frames = vec![Vec::with_capacity(scene.driven.len()); scene.frames as usize];
            for (k, trajectory) in data.trajectories.iter().enumerate() {
                let Some(trajectory) = trajectory else {
                    bail!(
                        "driven point {k} (particle {:?}) has no trajectory in scene.toml; \
                         pass --driven truth or --driven FILE.csv",
                        scene.driven[k].particle
                    );
                };
                for (f, p) in frames.iter_mut().zip(trajectory) {
                    f.push(*p);
                }
            }
            (frames, "scene.toml".to_string())
        }
    };
    if frames.len() < scene.frames as usize {
        bail!(
            "{source}: has {} frames, the scene needs {}",
            frames.len(),
            scene.frames
        );
    }
    if let Some((f, points)) = frames
        .iter()
        .enumerate()
        .find(|(_, p)| p.len() != scene.driven.len())
    {
        bail!(
            "{source}: frame {f} has {} driven points, the scene has {}",
            points.len(),
            scene.driven.len()
        );
    }
    Ok(frames)
}

fn print_summary(result: &RunResult) {
    println!(
        "{}: {} frames, total error {:.6}",
        result.scene,
        result.frames.len(),
        result.total_error
    );
    let Some(first) = result.frames.first() else {
        return;
    };
    for name in first.cameras.keys() {
        let ious: Vec<f64> = result.frames.iter().map(|f| f.cameras[name].iou).collect();
        let mean = ious.iter().sum::<f64>() / ious.len() as f64;
        let min = ious.iter().copied().fold(f64::INFINITY, f64::min);
        let usage = if first.cameras[name].usage.is_fit() {
            "fit"
        } else {
            "validate"
        };
        println!("  {name} ({usage}): IoU mean {mean:.6}, min {min:.6}");
    }
}
