//! `clothfit simulate`: a forward run with given fabric and driven motion, scored per camera.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clothfit_cloth::io::read_truth_driven;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::pipeline::{simulate_observed_frames, Observations};
use clothfit_cloth::scene::{InitialPose, SceneData};
use tracing::info;

use crate::args::SimulateArgs;
use crate::fabric_spec;
use crate::run_writer::{print_summary, write_run, RunFrames};

pub fn run(args: &SimulateArgs) -> Result<()> {
    let started = Instant::now();
    let data = crate::scene_input::load(&args.scene)?;
    let scene = &data.scene;
    let fabric = fabric_spec::resolve(args.fabric.as_deref(), &scene.fabric, &args.scene)?;
    let driven = driven_motion(args.driven.as_deref(), &data, &args.scene)?;
    let InitialPose::Known(pose) = scene.initial else {
        bail!(
            "{}: cloth.initial = \"estimate\": simulate needs a known pose (cloth.origin, cloth.yaw_deg)",
            args.scene.join("scene.toml").display()
        );
    };
    // A scene with `[tracking]` or `[silhouette_pull]` is pulled here too, as its fits are.
    let observations = Arc::new(Observations::new(&data));
    let positions = simulate_observed_frames(scene, &fabric, &pose, &driven, &observations)
        .context("simulating")?;
    let run = RunFrames {
        fabric,
        pose,
        driven: &driven,
        positions: &positions,
        evaluations: 1,
        wall_seconds: started.elapsed().as_secs_f64(),
        workers: 1,
    };
    let result = write_run(&args.out, &data, &run)?;
    info!(out = %args.out.display(), total_error = result.total_error, "simulation written");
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
