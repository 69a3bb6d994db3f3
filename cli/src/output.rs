//! The result directory: `result.json`, `mesh/`, `masks/`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clothfit_cloth::scene::RunResult;

/// Where a result (or truth) directory keeps the mesh of `frame`.
pub fn mesh_path(dir: &Path, frame: u32) -> PathBuf {
    dir.join("mesh").join(format!("{frame:06}.obj"))
}

/// Writes `result.json` into `dir`.
pub fn write_result(dir: &Path, result: &RunResult) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join("result.json");
    let json = serde_json::to_string_pretty(result).context("encoding result.json")?;
    std::fs::write(&path, json + "\n").with_context(|| format!("writing {}", path.display()))
}
