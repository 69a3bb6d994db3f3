//! A valid scene directory in a temp dir, built from `fixtures/scene.toml`, that each test
//! changes in exactly one way.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use clothfit_cloth::io::{mask_path, write_mask_png, SCENE_FILE};
use clothfit_cloth::raster::BitMask;
use tempfile::TempDir;

pub const FIXTURE: &str = include_str!("../fixtures/scene.toml");
pub const CAMERAS: [&str; 2] = ["top", "side"];
pub const FRAMES: u32 = 3;
pub const SIZE: (u32, u32) = (64, 48);
pub const TRAJECTORY: &str = "driven/1.csv";

/// What to put at one mask's path.
pub enum MaskFile {
    Missing,
    Bytes(Vec<u8>),
    Mask(BitMask),
}

/// The silhouette every camera sees in every frame unless a test says otherwise.
pub fn default_mask(frame: u32) -> BitMask {
    BitMask::from_fn(SIZE.0, SIZE.1, |x, y| {
        (10 + frame..50).contains(&x) && (10..40).contains(&y)
    })
}

#[must_use]
pub struct SceneDirBuilder {
    toml: String,
    masks: BTreeMap<(String, u32), MaskFile>,
    trajectory: String,
}

impl SceneDirBuilder {
    pub fn new() -> SceneDirBuilder {
        let mut trajectory = String::from("frame,x,y,z\n");
        for f in 0..FRAMES {
            trajectory += &format!("{f},1.0,{},0.8\n", 0.1 * f as f64);
        }
        SceneDirBuilder {
            toml: FIXTURE.to_string(),
            masks: BTreeMap::new(),
            trajectory,
        }
    }

    /// Replaces the single occurrence of `old` in `scene.toml`.
    pub fn edit(mut self, old: &str, new: &str) -> Self {
        assert_eq!(
            self.toml.matches(old).count(),
            1,
            "scene.toml must contain {old:?} exactly once"
        );
        self.toml = self.toml.replace(old, new);
        self
    }

    pub fn mask(mut self, camera: &str, frame: u32, file: MaskFile) -> Self {
        self.masks.insert((camera.to_string(), frame), file);
        self
    }

    pub fn trajectory(mut self, csv: &str) -> Self {
        self.trajectory = csv.to_string();
        self
    }

    pub fn build(mut self) -> SceneDir {
        let tmp = tempfile::tempdir().expect("temp dir");
        let dir = tmp.path();
        std::fs::write(dir.join(SCENE_FILE), &self.toml).expect("write scene.toml");
        for camera in CAMERAS {
            for frame in 0..FRAMES {
                let path = mask_path(dir, camera, frame);
                match self.masks.remove(&(camera.to_string(), frame)) {
                    None => write_mask_png(&path, &default_mask(frame)).expect("write mask"),
                    Some(MaskFile::Mask(m)) => write_mask_png(&path, &m).expect("write mask"),
                    Some(MaskFile::Bytes(b)) => std::fs::write(&path, b).expect("write bytes"),
                    Some(MaskFile::Missing) => {}
                }
            }
        }
        let traj = dir.join(TRAJECTORY);
        std::fs::create_dir_all(traj.parent().expect("has a parent")).expect("mkdir driven");
        std::fs::write(traj, &self.trajectory).expect("write trajectory");
        SceneDir { tmp }
    }
}

pub struct SceneDir {
    tmp: TempDir,
}

impl SceneDir {
    pub fn path(&self) -> &Path {
        self.tmp.path()
    }

    pub fn join(&self, rel: &str) -> PathBuf {
        self.tmp.path().join(rel)
    }
}
