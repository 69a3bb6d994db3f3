//! The result directory: `result.json`, `mesh/`, `masks/`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clothfit_cloth::raster::BitMask;
use clothfit_cloth::scene::RunResult;
use image::{Rgb, RgbImage};

/// Where a result (or truth) directory keeps the mesh of `frame`.
pub fn mesh_path(dir: &Path, frame: u32) -> PathBuf {
    dir.join("mesh").join(format!("{frame:06}.obj"))
}

/// Where a result directory keeps camera `camera`'s overlay of `frame`.
pub fn overlay_path(dir: &Path, camera: &str, frame: u32) -> PathBuf {
    dir.join("overlay")
        .join(camera)
        .join(format!("{frame:06}.png"))
}

/// Colours of an overlay: where both silhouettes agree, and where only one has cloth (the XOR).
const BOTH: Rgb<u8> = Rgb([200, 200, 200]);
const OBSERVED_ONLY: Rgb<u8> = Rgb([40, 110, 255]);
const SIMULATED_ONLY: Rgb<u8> = Rgb([255, 60, 40]);
const NEITHER: Rgb<u8> = Rgb([0, 0, 0]);

/// Writes an overlay of an observed and a simulated silhouette: grey where both have cloth,
/// blue where only the observation has, red where only the simulation has.
pub fn write_overlay(path: &Path, observed: &BitMask, simulated: &BitMask) -> Result<()> {
    let image = RgbImage::from_fn(observed.width(), observed.height(), |x, y| {
        match (observed.get(x, y), simulated.get(x, y)) {
            (true, true) => BOTH,
            (true, false) => OBSERVED_ONLY,
            (false, true) => SIMULATED_ONLY,
            (false, false) => NEITHER,
        }
    });
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    image
        .save(path)
        .with_context(|| format!("writing {}", path.display()))
}

/// Writes `result.json` into `dir`.
pub fn write_result(dir: &Path, result: &RunResult) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join("result.json");
    let json = serde_json::to_string_pretty(result).context("encoding result.json")?;
    std::fs::write(&path, json + "\n").with_context(|| format!("writing {}", path.display()))
}
