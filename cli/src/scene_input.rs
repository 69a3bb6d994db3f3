//! Scene directories as users have them, made into what the core loads: masks extracted from
//! colour frames when there are none, calibration files put inline (both need OpenCV, which
//! only this front end links).

use std::path::Path;

use anyhow::{Context, Result};
use clothfit_cloth::io::{load_scene_from, PreparedSceneDir, SCENE_FILE};
use clothfit_cloth::scene::{Scene, SceneData};
use clothfit_cloth::tracks::write_tracks;
use clothfit_proto::{bundle_from_prepared, SceneBundle};
use clothfit_tracking::{inline_calibrations, track, Footage, Method, TrackerParams};
use tracing::info;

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

/// `dir`'s scene.toml with calibration files inline, after extracting any missing masks,
/// tracking the footage when `[tracking]` names a missing `tracks/<method>.json`, and
/// extracting the prints when `[print]` names a missing directory.
fn prepare(dir: &Path) -> Result<String> {
    crate::commands::masks::ensure_masks(dir)?;
    let path = dir.join(SCENE_FILE);
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let text = inline_calibrations(dir, &path, &text)?;
    // A scene that does not parse has nothing to prepare; the loader reports what is wrong.
    // Prints first: tracking loads the scene, which needs them.
    if let Ok(scene) = Scene::from_toml_str(&text, &path) {
        if let Some(print) = &scene.print {
            crate::commands::masks::ensure_prints(dir, &print.masks)?;
        }
        ensure_tracks(dir, &scene)?;
    }
    Ok(text)
}

/// Tracks a scene once: when its `[tracking]` file is missing and is named after a method
/// (`tracks/markers.json`), runs that tracker and writes the file.
fn ensure_tracks(dir: &Path, scene: &Scene) -> Result<()> {
    let Some(tracking) = &scene.tracking else {
        return Ok(());
    };
    let file = dir.join(&tracking.tracks);
    let method = tracking
        .tracks
        .file_stem()
        .and_then(|s| s.to_str())
        .and_then(|s| s.parse::<Method>().ok());
    let (false, Some(method)) = (file.exists(), method) else {
        return Ok(());
    };
    info!(%method, tracks = %file.display(), "tracking the footage for [tracking]");
    // Loaded without the tracks it is about to write.
    let untracked = Scene {
        tracking: None,
        ..scene.clone()
    };
    let data = load_scene_from(&PreparedSceneDir {
        dir,
        scene_toml: untracked.to_toml_string(),
    })?;
    let params = TrackerParams::default();
    let mut footage = Footage::new(dir, &data, params.max_features)?;
    let run =
        track(&mut footage, method, &params).with_context(|| format!("tracking with {method}"))?;
    write_tracks(&file, &run.tracks)?;
    Ok(())
}
