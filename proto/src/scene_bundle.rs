//! Scenes on the wire: a [`pb::SceneBundle`] from a scene directory, and back to the files the
//! core loads scenes from.

use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

use clothfit_cloth::io::{
    load_scene_from, mask_file, mask_path, masks_file, InMemoryScene, PreparedSceneDir, SCENE_FILE,
};
use clothfit_cloth::scene::{SceneData, SceneError};

use crate::generated as pb;
use crate::ConversionError;

/// Reads a scene directory into a bundle, after loading it in full so that a defect is reported
/// against the files, before anything is sent.
pub fn bundle_from_dir(dir: &Path) -> Result<(SceneData, pb::SceneBundle), SceneError> {
    let path = dir.join(SCENE_FILE);
    let bytes = std::fs::read(&path).map_err(|source| SceneError::Read {
        path: path.clone(),
        source,
    })?;
    let scene_toml = String::from_utf8(bytes).map_err(|e| SceneError::Read {
        path,
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
    })?;
    bundle_from_prepared(dir, scene_toml)
}

/// [`bundle_from_dir`] with `scene_toml` in place of the directory's `scene.toml` (a front
/// end's prepared version of it); the other files come from `dir`.
pub fn bundle_from_prepared(
    dir: &Path,
    scene_toml: String,
) -> Result<(SceneData, pb::SceneBundle), SceneError> {
    let data = load_scene_from(&PreparedSceneDir {
        dir,
        scene_toml: scene_toml.clone(),
    })?;
    let read =
        |path: PathBuf| std::fs::read(&path).map_err(|source| SceneError::Read { path, source });
    let mut silhouettes = Vec::new();
    for camera in &data.scene.cameras {
        for frame in 0..data.scene.frames {
            silhouettes.push(pb::Silhouette {
                camera: camera.name.clone(),
                frame,
                png: read(mask_path(dir, &camera.name, frame))?,
            });
        }
    }
    // Tracks travel as the file's own bytes, so a worker parses and checks exactly what the
    // coordinator did, and the scene's content hash covers them.
    let tracks = data.scene.tracking.as_ref().map(|t| t.tracks.clone());
    // Print masks travel as files: only scenes with a `[print]` have them.
    let prints = data.scene.print.iter().flat_map(|print| {
        let frames = data.scene.frames;
        data.scene
            .cameras
            .iter()
            .filter(|c| c.usage.is_fit())
            .flat_map(move |c| (0..frames).map(move |f| masks_file(&print.masks, &c.name, f)))
    });
    let files = data
        .scene
        .driven
        .iter()
        .filter_map(|d| d.trajectory.clone())
        .chain(tracks)
        .chain(prints)
        .map(|rel| {
            Ok(pb::SceneFile {
                path: rel.to_string_lossy().replace('\\', "/"),
                content: read(dir.join(rel))?,
            })
        })
        .collect::<Result<_, SceneError>>()?;
    Ok((
        data,
        pb::SceneBundle {
            scene_toml,
            silhouettes,
            files,
        },
    ))
}

/// The bundle's content hash: hex SHA-256 of its encoding, the scene's id between the
/// coordinator and its workers.
pub fn scene_id(bundle: &pb::SceneBundle) -> String {
    crate::content_id(bundle)
}

/// The bundle as the files of a scene directory, so the core loads it with every check of a
/// directory. Errors name the bundle's field (`silhouettes[3].frame`); errors in the files' content
/// name them under `origin`.
pub fn bundle_files(
    bundle: &pb::SceneBundle,
    origin: &Path,
) -> Result<InMemoryScene, ConversionError> {
    let mut files = BTreeMap::new();
    files.insert(
        PathBuf::from(SCENE_FILE),
        bundle.scene_toml.clone().into_bytes(),
    );
    for (k, s) in bundle.silhouettes.iter().enumerate() {
        let field = format!("silhouettes[{k}]");
        if s.camera.is_empty() || !is_plain_name(&s.camera) {
            return Err(ConversionError::new(
                format!("{field}.camera"),
                format!("{:?} is not a camera name", s.camera),
            ));
        }
        if s.png.is_empty() {
            return Err(ConversionError::new(format!("{field}.png"), "is empty"));
        }
        let rel = mask_file(&s.camera, s.frame);
        if files.insert(rel, s.png.clone()).is_some() {
            return Err(ConversionError::new(
                field,
                format!("camera {} frame {} is given twice", s.camera, s.frame),
            ));
        }
    }
    for (k, f) in bundle.files.iter().enumerate() {
        let rel = PathBuf::from(&f.path);
        let relative = rel.components().all(|c| matches!(c, Component::Normal(_)));
        if f.path.is_empty() || !relative {
            return Err(ConversionError::new(
                format!("files[{k}].path"),
                format!("{:?} is not a path inside the scene", f.path),
            ));
        }
        if files.insert(rel, f.content.clone()).is_some() {
            return Err(ConversionError::new(
                format!("files[{k}].path"),
                format!("{:?} is given twice", f.path),
            ));
        }
    }
    Ok(InMemoryScene {
        origin: origin.to_path_buf(),
        files,
    })
}

/// A camera name usable as one path component.
fn is_plain_name(name: &str) -> bool {
    let mut parts = Path::new(name).components();
    matches!(parts.next(), Some(Component::Normal(_))) && parts.next().is_none()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bundle() -> pb::SceneBundle {
        pb::SceneBundle {
            scene_toml: "x".into(),
            silhouettes: vec![pb::Silhouette {
                camera: "cam0".into(),
                frame: 0,
                png: vec![1, 2, 3],
            }],
            files: Vec::new(),
        }
    }

    #[test]
    fn duplicate_silhouettes_and_escaping_paths_are_rejected() {
        let mut b = bundle();
        b.silhouettes.push(b.silhouettes[0].clone());
        let err = bundle_files(&b, Path::new("s")).expect_err("duplicate");
        assert_eq!(err.field, "silhouettes[1]");

        let mut b = bundle();
        b.files.push(pb::SceneFile {
            path: "../etc/passwd".into(),
            content: Vec::new(),
        });
        let err = bundle_files(&b, Path::new("s")).expect_err("escaping path");
        assert_eq!(err.field, "files[0].path");

        let mut b = bundle();
        b.silhouettes[0].camera = "../cam".into();
        let err = bundle_files(&b, Path::new("s")).expect_err("bad camera");
        assert_eq!(err.field, "silhouettes[0].camera");
    }

    #[test]
    fn the_id_follows_the_content() {
        let (a, mut b) = (bundle(), bundle());
        assert_eq!(scene_id(&a), scene_id(&b));
        b.silhouettes[0].png[0] = 9;
        assert_ne!(scene_id(&a), scene_id(&b));
        assert_eq!(scene_id(&a).len(), 64);
    }
}
