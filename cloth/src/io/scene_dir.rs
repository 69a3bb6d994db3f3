use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::math::Vec3;
use crate::raster::BitMask;
use crate::scene::{CameraUse, Scene, SceneCamera, SceneData, SceneError};
use crate::tracks::{parse_tracks, Tracks};

use super::csv::rows;
use super::mask_png::{decode_mask_bytes, MaskReadError};
use super::{create, write_error};

/// The scene description's file name inside a scene directory.
pub const SCENE_FILE: &str = "scene.toml";

const TRAJECTORY_HEADER: [&str; 4] = ["frame", "x", "y", "z"];

/// Where a scene directory keeps camera `camera`'s silhouette of `frame`.
pub fn mask_path(dir: &Path, camera: &str, frame: u32) -> PathBuf {
    dir.join(mask_file(camera, frame))
}

/// The silhouette's path relative to the scene directory.
pub fn mask_file(camera: &str, frame: u32) -> PathBuf {
    masks_file(Path::new("masks"), camera, frame)
}

/// The path of camera `camera`'s mask of frame `frame` in the mask directory `dir` (relative
/// to the scene directory): silhouettes under `masks`, prints under `[print] masks`.
pub fn masks_file(dir: &Path, camera: &str, frame: u32) -> PathBuf {
    dir.join(camera).join(format!("{frame:06}.png"))
}

/// Where a scene directory keeps camera `camera`'s colour frame `frame` (optional: the fit reads
/// masks, not images).
pub fn image_path(dir: &Path, camera: &str, frame: u32) -> PathBuf {
    dir.join(image_file(camera, frame))
}

/// The colour frame's path relative to the scene directory.
pub fn image_file(camera: &str, frame: u32) -> PathBuf {
    Path::new("images")
        .join(camera)
        .join(format!("{frame:06}.png"))
}

/// Where a scene's files come from: a directory, or files that arrived over the network.
pub trait SceneFiles {
    /// The path that errors about `rel` name.
    fn path(&self, rel: &Path) -> PathBuf;
    /// The contents of `rel` (relative to the scene); `NotFound` when there is no such file.
    fn read(&self, rel: &Path) -> std::io::Result<Vec<u8>>;
}

/// A scene directory on disk.
pub struct SceneDir<'a>(pub &'a Path);

impl SceneFiles for SceneDir<'_> {
    fn path(&self, rel: &Path) -> PathBuf {
        self.0.join(rel)
    }

    fn read(&self, rel: &Path) -> std::io::Result<Vec<u8>> {
        std::fs::read(self.0.join(rel))
    }
}

/// A scene directory on disk whose `scene.toml` is replaced by `scene_toml`: the file as a
/// front end prepared it (e.g. with calibration files put inline).
pub struct PreparedSceneDir<'a> {
    pub dir: &'a Path,
    pub scene_toml: String,
}

impl SceneFiles for PreparedSceneDir<'_> {
    fn path(&self, rel: &Path) -> PathBuf {
        self.dir.join(rel)
    }

    fn read(&self, rel: &Path) -> std::io::Result<Vec<u8>> {
        if rel == Path::new(SCENE_FILE) {
            Ok(self.scene_toml.clone().into_bytes())
        } else {
            std::fs::read(self.dir.join(rel))
        }
    }
}

/// A scene's files held in memory, keyed by their path relative to the scene; errors name
/// them under `origin` (e.g. "submitted scene").
#[derive(Clone, Debug, Default)]
pub struct InMemoryScene {
    pub origin: PathBuf,
    pub files: BTreeMap<PathBuf, Vec<u8>>,
}

impl SceneFiles for InMemoryScene {
    fn path(&self, rel: &Path) -> PathBuf {
        self.origin.join(rel)
    }

    fn read(&self, rel: &Path) -> std::io::Result<Vec<u8>> {
        self.files
            .get(rel)
            .cloned()
            .ok_or_else(|| std::io::Error::from(std::io::ErrorKind::NotFound))
    }
}

/// Loads and checks a scene directory: `scene.toml`, every camera's masks for frames
/// 0..frames-1, and the known driven trajectories.
pub fn load_scene(dir: &Path) -> Result<SceneData, SceneError> {
    load_scene_from(&SceneDir(dir))
}

/// Loads and checks a scene from any source of its files, with the checks of [`load_scene`].
pub fn load_scene_from(files: &impl SceneFiles) -> Result<SceneData, SceneError> {
    let text = read_text(files, Path::new(SCENE_FILE))?;
    let scene = Scene::from_toml_str(&text, &files.path(Path::new(SCENE_FILE)))?;
    let masks = scene
        .cameras
        .iter()
        .map(|camera| load_masks(files, Path::new("masks"), camera, scene.frames, true))
        .collect::<Result<_, _>>()?;
    // Validation cameras' prints are never scored, so none are read.
    let prints = scene
        .print
        .as_ref()
        .map(|print| {
            scene
                .cameras
                .iter()
                .map(|camera| match camera.usage {
                    CameraUse::Fit => load_masks(files, &print.masks, camera, scene.frames, false),
                    CameraUse::Validate => Ok(Vec::new()),
                })
                .collect::<Result<_, _>>()
        })
        .transpose()?;
    let trajectories = scene
        .driven
        .iter()
        .map(|d| {
            d.trajectory
                .as_ref()
                .map(|rel| load_trajectory(files, rel, scene.frames))
                .transpose()
        })
        .collect::<Result<_, _>>()?;
    let tracks = scene
        .tracking
        .as_ref()
        .map(|t| load_tracks(files, &t.tracks))
        .transpose()?;
    Ok(SceneData {
        scene,
        masks,
        prints,
        trajectories,
        tracks,
    })
}

/// Reads the tracks file `rel` names. Frames past the scene's are kept (and never asked
/// for), so one file can serve shorter cuts of a scene.
fn load_tracks(files: &impl SceneFiles, rel: &Path) -> Result<Tracks, SceneError> {
    let path = files.path(rel);
    let bytes = files.read(rel).map_err(|source| SceneError::Read {
        path: path.clone(),
        source,
    })?;
    Ok(parse_tracks(&bytes, &path)?)
}

/// Writes `scene.toml` into `dir` (created if needed); masks and truth are written separately.
pub fn write_scene(dir: &Path, scene: &Scene) -> Result<(), SceneError> {
    let path = dir.join(SCENE_FILE);
    let mut w = create(&path)?;
    w.write_all(scene.to_toml_string().as_bytes())
        .and_then(|()| w.flush())
        .map_err(write_error(&path))
}

fn read_text(files: &impl SceneFiles, rel: &Path) -> Result<String, SceneError> {
    let path = files.path(rel);
    let bytes = files.read(rel).map_err(|source| SceneError::Read {
        path: path.clone(),
        source,
    })?;
    String::from_utf8(bytes).map_err(|e| SceneError::Read {
        path,
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
    })
}

/// Camera `camera`'s masks of frames 0..frames-1 from the mask directory `dir`; with
/// `cloth_at_first`, frame 0's must show some cloth (a silhouette anchors the fit; a print may
/// be plain).
fn load_masks(
    files: &impl SceneFiles,
    dir: &Path,
    camera: &SceneCamera,
    frames: u32,
    cloth_at_first: bool,
) -> Result<Vec<BitMask>, SceneError> {
    let name = &camera.name;
    let expected = (camera.camera.width(), camera.camera.height());
    (0..frames)
        .map(|frame| {
            let rel = masks_file(dir, name, frame);
            let path = files.path(&rel);
            let bytes = files.read(&rel).map_err(MaskReadError::Io);
            let mask = bytes
                .and_then(|b| decode_mask_bytes(&b))
                .map_err(|e| match e {
                    MaskReadError::Io(e) if e.kind() == std::io::ErrorKind::NotFound => {
                        SceneError::MissingMask {
                            camera: name.clone(),
                            frame,
                            path: path.clone(),
                        }
                    }
                    MaskReadError::Io(source) => SceneError::Read {
                        path: path.clone(),
                        source,
                    },
                    MaskReadError::Decode(source) => SceneError::MaskDecode {
                        camera: name.clone(),
                        frame,
                        path: path.clone(),
                        source,
                    },
                })?;
            let found = (mask.width(), mask.height());
            if found != expected {
                return Err(SceneError::MaskSize {
                    camera: name.clone(),
                    frame,
                    path,
                    expected,
                    found,
                });
            }
            if cloth_at_first && frame == 0 && mask.count_ones() == 0 {
                return Err(SceneError::EmptyFirstMask {
                    camera: name.clone(),
                    path,
                });
            }
            Ok(mask)
        })
        .collect()
}

/// Reads a `frame,x,y,z` trajectory covering frames 0..frames-1 (rows in any order; rows for
/// later frames are allowed and ignored, so one file can serve shorter cuts of a scene).
fn load_trajectory(
    files: &impl SceneFiles,
    rel: &Path,
    frames: u32,
) -> Result<Vec<Vec3>, SceneError> {
    let text = read_text(files, rel)?;
    let path = &files.path(rel);
    let mut positions: Vec<Option<Vec3>> = vec![None; frames as usize];
    for row in rows(path, &text, &TRAJECTORY_HEADER)? {
        let frame = row.uint(path, 0, "frame")?;
        let p = Vec3::new(
            row.real(path, 1, "x")?,
            row.real(path, 2, "y")?,
            row.real(path, 3, "z")?,
        );
        if !p.iter().all(|v| v.is_finite()) {
            return Err(SceneError::NonFiniteSample {
                path: path.to_path_buf(),
                line: row.line,
                frame,
            });
        }
        let Some(slot) = positions.get_mut(frame as usize) else {
            continue;
        };
        if slot.is_some() {
            return Err(super::csv::syntax(
                path,
                row.line,
                format!("frame {frame} appears twice"),
            ));
        }
        *slot = Some(p);
    }
    positions
        .into_iter()
        .enumerate()
        .map(|(frame, p)| {
            p.ok_or(SceneError::MissingFrame {
                path: path.to_path_buf(),
                frame: frame as u32,
            })
        })
        .collect()
}
