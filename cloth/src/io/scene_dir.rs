use std::io::Write;
use std::path::{Path, PathBuf};

use crate::math::Vec3;
use crate::raster::BitMask;
use crate::scene::{Scene, SceneCamera, SceneData, SceneError};

use super::csv::rows;
use super::mask_png::{decode_mask, MaskReadError};
use super::{create, read_text, write_error};

/// The scene description's file name inside a scene directory.
pub const SCENE_FILE: &str = "scene.toml";

const TRAJECTORY_HEADER: [&str; 4] = ["frame", "x", "y", "z"];

/// Where a scene directory keeps camera `camera`'s silhouette of `frame`.
pub fn mask_path(dir: &Path, camera: &str, frame: u32) -> PathBuf {
    dir.join("masks")
        .join(camera)
        .join(format!("{frame:06}.png"))
}

/// Loads and checks a scene directory: `scene.toml`, every camera's masks for frames
/// 0..frames-1, and the known driven trajectories.
pub fn load_scene(dir: &Path) -> Result<SceneData, SceneError> {
    let file = dir.join(SCENE_FILE);
    let text = read_text(&file)?;
    let scene = Scene::from_toml_str(&text, &file)?;
    let masks = scene
        .cameras
        .iter()
        .map(|camera| load_masks(dir, camera, scene.frames))
        .collect::<Result<_, _>>()?;
    let trajectories = scene
        .driven
        .iter()
        .map(|d| {
            d.trajectory
                .as_ref()
                .map(|rel| load_trajectory(&dir.join(rel), scene.frames))
                .transpose()
        })
        .collect::<Result<_, _>>()?;
    Ok(SceneData {
        scene,
        masks,
        trajectories,
    })
}

/// Writes `scene.toml` into `dir` (created if needed); masks and truth are written separately.
pub fn write_scene(dir: &Path, scene: &Scene) -> Result<(), SceneError> {
    let path = dir.join(SCENE_FILE);
    let mut w = create(&path)?;
    w.write_all(scene.to_toml_string().as_bytes())
        .and_then(|()| w.flush())
        .map_err(write_error(&path))
}

fn load_masks(dir: &Path, camera: &SceneCamera, frames: u32) -> Result<Vec<BitMask>, SceneError> {
    let name = &camera.name;
    let expected = (camera.camera.width(), camera.camera.height());
    (0..frames)
        .map(|frame| {
            let path = mask_path(dir, name, frame);
            let mask = decode_mask(&path).map_err(|e| match e {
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
            if frame == 0 && mask.count_ones() == 0 {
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
fn load_trajectory(path: &Path, frames: u32) -> Result<Vec<Vec3>, SceneError> {
    let text = read_text(path)?;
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
