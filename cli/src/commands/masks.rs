//! `clothfit masks`: silhouettes from colour frames, for scenes recorded without masks.

use std::path::Path;

use anyhow::{Context, Result};
use clothfit_cloth::io::{mask_path, masks_file, read_mask_png, write_mask_png, SCENE_FILE};
use clothfit_cloth::scene::{PrintSettings, Scene};
use clothfit_tracking::{extract_print, extract_silhouette, ColourKey, Recording};
use tracing::info;

use crate::args::MasksArgs;

pub fn run(args: &MasksArgs) -> Result<()> {
    let key = ColourKey {
        background: args.background.as_ref().map(|c| [c[2], c[1], c[0]]),
        threshold: args.threshold,
        chroma_threshold: args.chroma_threshold,
        ..ColourKey::default()
    };
    let written = extract(&args.scene, &key, args.force)?;
    println!(
        "wrote {written} masks under {}",
        args.scene.join("masks").display()
    );
    if let Some(prints) = &args.prints {
        let written = extract_prints(&args.scene, prints, args.saturation, args.force)?;
        println!(
            "wrote {written} print masks under {}",
            args.scene.join(prints).display()
        );
    }
    Ok(())
}

/// Extracts masks with the default colour key when a scene has colour frames but no masks/,
/// so that every command reading masks can start from footage alone.
pub fn ensure_masks(dir: &Path) -> Result<()> {
    if !dir.join("masks").exists() && has_footage(dir) {
        info!(scene = %dir.display(), "no masks/: extracting silhouettes from the colour frames");
        extract(dir, &ColourKey::default(), false)?;
    }
    Ok(())
}

/// Extracts the fit cameras' prints into `prints` (relative to `dir`) with the default
/// saturation when that directory is missing and the scene has colour frames.
pub fn ensure_prints(dir: &Path, prints: &Path) -> Result<()> {
    if !dir.join(prints).exists() && has_footage(dir) {
        info!(prints = %dir.join(prints).display(), "no print masks: extracting them from the colour frames");
        extract_prints(dir, prints, PrintSettings::SATURATION, false)?;
    }
    Ok(())
}

/// Whether `dir` holds colour frames: an `images/` folder or a camera video beside scene.toml.
fn has_footage(dir: &Path) -> bool {
    dir.join("images").is_dir()
        || std::fs::read_dir(dir).is_ok_and(|entries| {
            entries.flatten().any(|e| {
                e.path()
                    .extension()
                    .and_then(|x| x.to_str())
                    .is_some_and(|x| clothfit_tracking::VIDEO_EXTENSIONS.contains(&x))
            })
        })
}

/// The scene of `dir`, its calibration files put inline.
fn read_scene(dir: &Path) -> Result<Scene> {
    let scene_file = dir.join(SCENE_FILE);
    let text = std::fs::read_to_string(&scene_file)
        .with_context(|| format!("reading {}", scene_file.display()))?;
    let text = clothfit_tracking::inline_calibrations(dir, &scene_file, &text)?;
    Ok(Scene::from_toml_str(&text, &scene_file)?)
}

/// Writes `<prints>/<camera>/<frame>.png` for every fit camera and frame, within the
/// silhouettes of `masks/`; returns how many.
fn extract_prints(dir: &Path, prints: &Path, saturation: f64, force: bool) -> Result<usize> {
    anyhow::ensure!(
        saturation.is_finite() && (0.0..1.0).contains(&saturation),
        "--saturation {saturation}: must be in [0, 1)"
    );
    let scene = read_scene(dir)?;
    let mut written = 0;
    for camera in scene.cameras.iter().filter(|c| c.usage.is_fit()) {
        let mut recording = Recording::open(dir, &camera.name, scene.frames)?;
        for frame in 0..scene.frames {
            let out = dir.join(masks_file(prints, &camera.name, frame));
            if out.exists() && !force {
                continue;
            }
            let source = format!("camera {} frame {frame}", camera.name);
            let silhouette = read_mask_png(&mask_path(dir, &camera.name, frame))?;
            let image = recording.colour(frame)?;
            let print = extract_print(&image, &silhouette, saturation).with_context(|| source)?;
            write_mask_png(&out, &print)?;
            written += 1;
        }
    }
    Ok(written)
}

/// Writes `masks/<camera>/<frame>.png` for every camera and frame; returns how many.
fn extract(dir: &Path, key: &ColourKey, force: bool) -> Result<usize> {
    let scene = read_scene(dir)?;
    let mut written = 0;
    for camera in &scene.cameras {
        let (w, h) = (camera.camera.width(), camera.camera.height());
        let mut recording = Recording::open(dir, &camera.name, scene.frames)?;
        for frame in 0..scene.frames {
            let out = mask_path(dir, &camera.name, frame);
            if out.exists() && !force {
                continue;
            }
            let source = format!("camera {} frame {frame}", camera.name);
            let image = recording.colour(frame)?;
            let mask = extract_silhouette(&image, key).with_context(|| source.clone())?;
            anyhow::ensure!(
                (mask.width(), mask.height()) == (w, h),
                "{source}: {}×{} pixels, but camera {} has image_size [{w}, {h}]",
                mask.width(),
                mask.height(),
                camera.name
            );
            write_mask_png(&out, &mask)?;
            written += 1;
        }
    }
    Ok(written)
}
