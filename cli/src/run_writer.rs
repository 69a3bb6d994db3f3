//! Writes a run (a simulation or a fit) as a result directory: `result.json`, `mesh/`,
//! `masks/`, `overlay/`.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use clothfit_cloth::io::{mask_path, write_mask_png, write_obj};
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::pipeline::{fit_error, FrameScorer};
use clothfit_cloth::scene::{CameraScore, FrameResult, RunResult, SceneData};

use crate::output::{mesh_path, overlay_path, write_overlay, write_result};

/// What a run produced, frame by frame.
pub struct RunFrames<'a> {
    pub fabric: Fabric,
    pub pose: Pose,
    /// Driven positions, `driven[frame][point]`.
    pub driven: &'a [Vec<Vec3>],
    /// Cloth positions, `positions[frame][particle]`.
    pub positions: &'a [Vec<Vec3>],
    pub evaluations: u64,
    pub wall_seconds: f64,
    pub workers: u32,
}

/// Scores every frame in every camera and writes the result directory `out`.
pub fn write_run(out: &Path, data: &SceneData, run: &RunFrames) -> Result<RunResult> {
    let scene = &data.scene;
    let mut scorer = FrameScorer::new(data);
    let uvs = scene.grid.uvs();
    let mut frames = Vec::with_capacity(run.positions.len());
    for (frame, positions) in run.positions.iter().enumerate() {
        let frame = frame as u32;
        let scores = scorer.score(frame, positions)?;
        let mut cameras = BTreeMap::new();
        for (c, (camera, s)) in scene.cameras.iter().zip(&scores).enumerate() {
            let simulated = scorer.render(c, positions);
            let observed = scorer.observations().observed(c, frame)?.mask();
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
        frames.push(FrameResult {
            frame,
            driven: run.driven[frame as usize]
                .iter()
                .map(|p| [p.x, p.y, p.z])
                .collect(),
            error: fit_error(&scores),
            cameras,
        });
    }
    let result = RunResult {
        scene: scene.name.clone(),
        fabric: run.fabric,
        initial_pose: run.pose,
        total_error: frames.iter().map(|f| f.error).sum(),
        frames,
        evaluations: run.evaluations,
        wall_seconds: run.wall_seconds,
        workers: run.workers,
    };
    write_result(out, &result)?;
    Ok(result)
}

/// Prints the per-camera IoU summary of a result.
pub fn print_summary(result: &RunResult) {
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
