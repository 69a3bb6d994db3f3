//! `clothfit simulate`: a forward run with given fabric and driven motion, scored per camera;
//! with `--result`, a fit's result replayed (the inner fit simulates each frame as this does).

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clothfit_cloth::io::read_truth_driven;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::pipeline::{simulate_observed_frames, Observations};
use clothfit_cloth::scene::{InitialPose, RunResult, SceneData};
use tracing::info;

use crate::args::SimulateArgs;
use crate::fabric_spec;
use crate::run_writer::{print_summary, write_run, RunFrames};

pub fn run(args: &SimulateArgs) -> Result<()> {
    let started = Instant::now();
    let data = crate::scene_input::load(&args.scene)?;
    let scene = &data.scene;
    let replayed = (args.result.as_deref())
        .map(|path| read_result(path).map(|result| (path, result)))
        .transpose()?;
    let base = replayed.as_ref().map_or(&scene.fabric, |(_, r)| &r.fabric);
    let fabric = fabric_spec::resolve(args.fabric.as_deref(), base, &args.scene)?;
    let motion = match (&replayed, args.driven.as_deref()) {
        (Some((path, result)), None) => result_motion(result, path)?,
        (_, spec) => driven_motion(spec, &data, &args.scene)?,
    };
    check_motion(&motion, &data)?;
    let driven = motion.frames;
    let pose = match (&replayed, &scene.initial) {
        (Some((_, result)), _) => result.initial_pose,
        (None, InitialPose::Known(pose)) => *pose,
        (None, _) => bail!(
            "{}: cloth.initial = \"estimate\": simulate needs a known pose (cloth.origin, \
             cloth.yaw_deg) or a fit's --result",
            args.scene.join("scene.toml").display()
        ),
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

/// A `result.json`, with a reason naming the file where it cannot be read or its fabric is
/// not one a simulation accepts.
fn read_result(path: &Path) -> Result<RunResult> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let result: RunResult = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a result.json", path.display()))?;
    if let Err((param, reason)) = result.fabric.validate() {
        bail!(
            "{}: fabric.{} {reason} (got {})",
            path.display(),
            param.name(),
            result.fabric.get(param)
        );
    }
    Ok(result)
}

/// The driven positions `[frame][point]` of the result read from `path`, whose frames must be
/// its frames 0, 1, 2, … in order.
fn result_motion(result: &RunResult, path: &Path) -> Result<Motion> {
    let misplaced = (result.frames.iter().enumerate()).find(|(k, f)| f.frame as usize != *k);
    if let Some((k, f)) = misplaced {
        bail!(
            "{}: frames[{k}] is frame {}, not frame {k}",
            path.display(),
            f.frame
        );
    }
    let frames = (result.frames.iter())
        .map(|f| {
            f.driven
                .iter()
                .map(|p| Vec3::new(p[0], p[1], p[2]))
                .collect()
        })
        .collect();
    Ok(Motion {
        frames,
        source: path.display().to_string(),
    })
}

/// Driven positions `[frame][point]` and where they came from.
struct Motion {
    frames: Vec<Vec<Vec3>>,
    source: String,
}

/// Whether `motion` has every frame of the scene, each with every driven point.
fn check_motion(motion: &Motion, data: &SceneData) -> Result<()> {
    let scene = &data.scene;
    let Motion { frames, source } = motion;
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
    Ok(())
}

/// Driven positions `[frame][point]` for every frame of the scene.
fn driven_motion(spec: Option<&str>, data: &SceneData, scene_dir: &Path) -> Result<Motion> {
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
    Ok(Motion { frames, source })
}
