//! Harness for end-to-end tests: runs the `clothfit` binary built next to the test executable
//! (`cargo test` builds it, because the `cli` package has integration tests of its own) in
//! temporary directories.

pub mod cluster;
mod truth_tracks;

pub use truth_tracks::truth_tracks;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `clothfit` binary of the current build profile.
pub fn clothfit_bin() -> PathBuf {
    // Test executables live in target/<profile>/deps; binaries one level up.
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile> directory");
    let bin = dir.join(format!("clothfit{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} is missing: run the workspace tests (`cargo test --workspace`), which build it",
        bin.display()
    );
    bin
}

/// The result of one run of the binary.
pub struct Run {
    pub output: Output,
}

impl Run {
    pub fn stdout(&self) -> String {
        String::from_utf8_lossy(&self.output.stdout).into_owned()
    }

    pub fn stderr(&self) -> String {
        String::from_utf8_lossy(&self.output.stderr).into_owned()
    }

    /// Panics with both streams unless the run succeeded.
    pub fn success(self) -> Run {
        assert!(
            self.output.status.success(),
            "clothfit failed ({}):\nstdout:\n{}\nstderr:\n{}",
            self.output.status,
            self.stdout(),
            self.stderr()
        );
        self
    }

    /// Panics unless the run failed with a message containing `needle` on stderr.
    pub fn failure_mentioning(self, needle: &str) -> Run {
        assert!(
            !self.output.status.success(),
            "clothfit unexpectedly succeeded:\n{}",
            self.stdout()
        );
        assert!(
            self.stderr().contains(needle),
            "stderr lacks `{needle}`:\n{}",
            self.stderr()
        );
        self
    }
}

/// Runs `clothfit ARGS…` with logs kept to warnings.
pub fn clothfit(args: &[&str]) -> Run {
    let output = Command::new(clothfit_bin())
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("clothfit runs");
    Run { output }
}

/// Runs `clothfit simulate SCENE --out OUT` with the scene's true fabric and motion.
pub fn simulate_truth(scene: &str, out: &Path) -> Run {
    let out = out.to_str().expect("utf-8 temp path");
    clothfit(&[
        "simulate", scene, "--out", out, "--fabric", "truth", "--driven", "truth",
    ])
}

/// Writes a small lift-corner scene (10×10 particles, `frames` frames, 320×240 images) into
/// `dir` and returns its path as a string.
pub fn small_scene(dir: &Path, frames: u32) -> String {
    let path = dir.join("scene");
    let p = path.to_str().expect("utf-8 temp path").to_string();
    let frames = frames.to_string();
    clothfit(&[
        "synth",
        "--out",
        &p,
        "--resolution",
        "10",
        "--frames",
        &frames,
        "--size",
        "320,240",
    ])
    .success();
    p
}

/// Runs `clothfit synth` for a lift-corner scene at `out` with `resolution`² particles,
/// `frames` frames, 160×120 masks and no colour frames, and `extra` arguments.
pub fn synth_masks_only(out: &Path, resolution: u32, frames: u32, extra: &[&str]) -> Run {
    let (resolution, frames) = (resolution.to_string(), frames.to_string());
    let mut args = vec![
        "synth",
        "--out",
        out.to_str().expect("utf-8 temp path"),
        "--resolution",
        &resolution,
        "--frames",
        &frames,
        "--size",
        "160,120",
        "--no-images",
    ];
    args.extend_from_slice(extra);
    clothfit(&args)
}

/// A lift-corner scene from `clothfit synth` (`resolution`² particles, `frames` frames,
/// 160×120 masks, no colour frames) in a temporary directory, and its bundle as a job
/// carries it.
pub fn synth_bundle(
    resolution: u32,
    frames: u32,
) -> (tempfile::TempDir, clothfit_proto::SceneBundle) {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("scene");
    synth_masks_only(&path, resolution, frames, &[]).success();
    let (_, bundle) = clothfit_proto::bundle_from_dir(&path).expect("scene loads");
    (dir, bundle)
}

/// Reads a `result.json` as loose JSON.
pub fn read_result(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("result.json")).expect("result.json written");
    serde_json::from_str(&text).expect("result.json is JSON")
}
