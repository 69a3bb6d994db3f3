//! `clothfit masks`: silhouettes from colour frames, for scenes recorded without masks.

use std::path::Path;

use anyhow::{Context, Result};
use clothfit_cloth::io::{image_path, mask_path, write_mask_png, SCENE_FILE};
use clothfit_cloth::scene::Scene;
use clothfit_tracking::{extract_silhouette, read_colour, ColourKey};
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
    if !dir.join("masks").exists() && dir.join("images").is_dir() {
        info!(scene = %dir.display(), "no masks/: extracting silhouettes from images/");
        extract(dir, &ColourKey::default(), false)?;
    }
    Ok(())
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
        for frame in 0..scene.frames {
            let out = mask_path(dir, &camera.name, frame);
            if out.exists() && !force {
                continue;
            }
            let source = image_path(dir, &camera.name, frame);
            let image = read_colour(&source)?;
            let mask =
                extract_silhouette(&image, key).with_context(|| format!("{}", source.display()))?;
            anyhow::ensure!(
                (mask.width(), mask.height()) == (w, h),
                "{}: {}×{} pixels, but camera {} has image_size [{w}, {h}]",
                source.display(),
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
