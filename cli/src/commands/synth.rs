//! `clothfit synth`: writes a synthetic scene with its ground truth.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clothfit_cloth::dynamics::Substeps;
use clothfit_cloth::io::{
    image_path, load_scene, mask_path, masks_file, write_colour_png, write_mask_png, write_obj,
    write_scene, write_truth_driven, write_truth_fabric, SCENE_FILE,
};
use clothfit_cloth::math::Vec3;
use clothfit_cloth::pipeline::{render_masks, simulate_frames};
use clothfit_cloth::raster::{BitMask, DotTextureParams, TexturedParams, TexturedRenderer};
use clothfit_cloth::scene::{InitialPose, PrintSettings, Scene, SilhouettePull};
use clothfit_cloth::synth::{lift_corner, LiftCornerParams};
use clothfit_tracking::{bgr_from_rgb, extract_print, write_video};
use tracing::info;

use crate::args::{Preset, SynthArgs};
use crate::output::mesh_path;

pub fn run(args: &SynthArgs) -> Result<()> {
    let Preset::LiftCorner = args.preset;
    let params = LiftCornerParams {
        resolution: args.resolution,
        frames: args.frames,
        seed: args.seed,
        image_size: args.size,
        ..LiftCornerParams::default()
    };
    anyhow::ensure!(params.resolution >= 2, "--resolution must be at least 2");
    anyhow::ensure!(params.frames >= 1, "--frames must be at least 1");
    let mut synth = lift_corner(&params).context("building the synthetic cameras")?;
    if let Some(n) = args.substeps {
        synth.scene.sim.substeps = Substeps::Fixed(n);
    }
    synth.scene.silhouette_pull = args.silhouette_pull.map(|rate| SilhouettePull {
        rate,
        reach: SilhouettePull::DEFAULT_REACH,
    });
    let footage = !args.no_images || args.video;
    anyhow::ensure!(
        args.print_weight.is_finite() && args.print_weight >= 0.0,
        "--print-weight {}: must be finite and >= 0",
        args.print_weight
    );
    synth.scene.print = (footage && args.print_weight > 0.0).then(|| PrintSettings {
        masks: PathBuf::from("prints"),
        weight: args.print_weight,
    });
    let dir = &args.out;
    write_scene(dir, &synth.scene)?;
    // Simulate the scene as read back from disk, so that `simulate` on it repeats this run
    // bit for bit.
    let scene = reread(dir)?;
    let InitialPose::Known(pose) = scene.initial else {
        unreachable!("the preset always knows its pose")
    };
    let frames = simulate_frames(&scene, &synth.fabric, &pose, &synth.driven)
        .context("simulating the synthetic scene")?;
    let masks = render_masks(&scene, &frames);
    for (camera, camera_masks) in scene.cameras.iter().zip(&masks) {
        for (frame, mask) in camera_masks.iter().enumerate() {
            write_mask_png(&mask_path(dir, &camera.name, frame as u32), mask)?;
        }
    }
    if footage {
        let footage = Footage {
            images: !args.no_images,
            video: args.video,
            prints: scene.print.as_ref().map(|p| p.masks.as_path()),
        };
        write_footage(dir, &scene, &frames, &masks, args.seed, &footage)?;
    }
    let truth = dir.join("truth");
    write_truth_fabric(&truth.join("fabric.toml"), &synth.fabric)?;
    write_truth_driven(&truth.join("driven.csv"), &synth.driven)?;
    let (triangles, uvs) = (scene.grid.triangles(), scene.grid.uvs());
    for (frame, positions) in frames.iter().enumerate() {
        write_obj(
            &mesh_path(&truth, frame as u32),
            positions,
            Some(&uvs),
            &triangles,
        )?;
    }
    // The scene must load as any other would: this catches, e.g., a camera that misses the cloth.
    load_scene(dir).context("checking the written scene")?;
    info!(dir = %dir.display(), frames = scene.frames, cameras = scene.cameras.len(), "scene written");
    println!(
        "wrote {} ({} frames, {} cameras)",
        dir.display(),
        scene.frames,
        scene.cameras.len()
    );
    Ok(())
}

/// What footage to write.
struct Footage<'a> {
    images: bool,
    video: bool,
    /// The fit cameras' prints' directory, when they are written.
    prints: Option<&'a Path>,
}

/// Writes every camera's colour frames (as images, a video, or both): the cloth printed with a
/// pattern seeded by `seed`; and the fit cameras' prints within `masks`, when asked. Image
/// frames are written one at a time, so memory does not grow with the clip unless a video
/// collects them.
fn write_footage(
    dir: &Path,
    scene: &Scene,
    frames: &[Vec<Vec3>],
    masks: &[Vec<BitMask>],
    seed: u64,
    footage: &Footage,
) -> Result<()> {
    let (triangles, uvs) = (scene.grid.triangles(), scene.grid.uvs());
    let mut renderer = footage_renderer(seed);
    for (camera, masks) in scene.cameras.iter().zip(masks) {
        let mut clip = Vec::new();
        let prints = footage.prints.filter(|_| camera.usage.is_fit());
        for (frame, positions) in frames.iter().enumerate() {
            let image = renderer.render(&camera.camera, positions, &uvs, &triangles);
            if footage.images {
                write_colour_png(&image_path(dir, &camera.name, frame as u32), image)?;
            }
            if footage.video || prints.is_some() {
                let bgr = bgr_from_rgb(image.width(), image.height(), image.as_raw())?;
                if let Some(prints) = prints {
                    let print = extract_print(&bgr, &masks[frame], PrintSettings::SATURATION)?;
                    let rel = masks_file(prints, &camera.name, frame as u32);
                    write_mask_png(&dir.join(rel), &print)?;
                }
                if footage.video {
                    clip.push(bgr);
                }
            }
        }
        if footage.video {
            write_video(&dir.join(format!("{}.avi", camera.name)), &clip, scene.fps)?;
        }
    }
    Ok(())
}

/// The fit cameras' prints of the clip `frames` (whose masks are `masks`), as `clothfit synth`
/// writes them with a pattern seeded by `seed`, held in memory: `prints[camera][frame]`, none
/// for a validation camera.
pub(crate) fn prints_in_memory(
    scene: &Scene,
    frames: &[Vec<Vec3>],
    masks: &[Vec<BitMask>],
    seed: u64,
) -> Result<Vec<Vec<BitMask>>> {
    let (triangles, uvs) = (scene.grid.triangles(), scene.grid.uvs());
    let mut renderer = footage_renderer(seed);
    let mut prints = Vec::with_capacity(scene.cameras.len());
    for (camera, masks) in scene.cameras.iter().zip(masks) {
        let mut camera_prints = Vec::new();
        for (positions, mask) in frames.iter().zip(masks).filter(|_| camera.usage.is_fit()) {
            let image = renderer.render(&camera.camera, positions, &uvs, &triangles);
            let bgr = bgr_from_rgb(image.width(), image.height(), image.as_raw())?;
            camera_prints.push(extract_print(&bgr, mask, PrintSettings::SATURATION)?);
        }
        prints.push(camera_prints);
    }
    Ok(prints)
}

/// The renderer of the colour frames, their dots seeded by `seed`.
fn footage_renderer(seed: u64) -> TexturedRenderer {
    TexturedRenderer::new(TexturedParams {
        texture: DotTextureParams {
            seed,
            ..DotTextureParams::default()
        },
        ..TexturedParams::default()
    })
}

/// Writes the default lift-corner scene for a fit only: masks and truth, no colour frames
/// (the fit reads masks).
pub fn write_fit_scene(dir: &Path, resolution: usize, frames: u32) -> Result<()> {
    run(&fit_scene(dir, resolution, frames))
}

/// [`write_fit_scene`] with the colour frames and the fit cameras' prints, and a `[print]`
/// table: the scene `clothfit synth` writes by default.
pub fn write_printed_scene(dir: &Path, resolution: usize, frames: u32) -> Result<()> {
    run(&SynthArgs {
        no_images: false,
        print_weight: PrintSettings::SUGGESTED_WEIGHT,
        ..fit_scene(dir, resolution, frames)
    })
}

fn fit_scene(dir: &Path, resolution: usize, frames: u32) -> SynthArgs {
    SynthArgs {
        preset: Preset::LiftCorner,
        out: dir.to_path_buf(),
        resolution,
        frames,
        seed: 1,
        substeps: None,
        silhouette_pull: None,
        size: (640, 480),
        no_images: true,
        video: false,
        print_weight: 0.0,
    }
}

fn reread(dir: &Path) -> Result<Scene> {
    let file = dir.join(SCENE_FILE);
    let text =
        std::fs::read_to_string(&file).with_context(|| format!("reading {}", file.display()))?;
    Ok(Scene::from_toml_str(&text, &file)?)
}
