//! `clothfit masks`: silhouettes from colour frames, for scenes recorded without masks.

use std::path::Path;

use anyhow::{Context, Result};
use clothfit_cloth::io::{mask_path, write_mask_png, SCENE_FILE};
use clothfit_cloth::scene::Scene;
use clothfit_tracking::{extract_silhouette, ColourKey, Recording};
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

/// Writes `masks/<camera>/<frame>.png` for every camera and frame; returns how many.
fn extract(dir: &Path, key: &ColourKey, force: bool) -> Result<usize> {
    let scene_file = dir.join(SCENE_FILE);
    let text = std::fs::read_to_string(&scene_file)
        .with_context(|| format!("reading {}", scene_file.display()))?;
    let text = clothfit_tracking::inline_calibrations(dir, &scene_file, &text)?;
    let scene = Scene::from_toml_str(&text, &scene_file)?;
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
