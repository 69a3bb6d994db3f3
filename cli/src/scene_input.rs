//! Scene directories as users have them, made into what the core loads: masks extracted from
//! colour frames when there are none, calibration files put inline (both need OpenCV, which
//! only this front end links).

use std::path::Path;

use anyhow::{Context, Result};
use clothfit_cloth::io::{load_scene_from, PreparedSceneDir, SCENE_FILE};
use clothfit_cloth::scene::SceneData;
use clothfit_proto::{bundle_from_prepared, SceneBundle};
use clothfit_tracking::inline_calibrations;

/// The scene in `dir`, loaded and checked.
pub fn load(dir: &Path) -> Result<SceneData> {
    let scene_toml = prepare(dir)?;
    Ok(load_scene_from(&PreparedSceneDir { dir, scene_toml })?)
}

/// The scene in `dir` and its bundle for a job.
pub fn bundle(dir: &Path) -> Result<(SceneData, SceneBundle)> {
    let scene_toml = prepare(dir)?;
    Ok(bundle_from_prepared(dir, scene_toml)?)
}

/// `dir`'s scene.toml with calibration files inline, after extracting any missing masks.
fn prepare(dir: &Path) -> Result<String> {
    crate::commands::masks::ensure_masks(dir)?;
    let path = dir.join(SCENE_FILE);
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok(inline_calibrations(dir, &path, &text)?)
}
