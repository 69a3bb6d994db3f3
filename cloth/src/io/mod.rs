//! The filesystem shell of the core: scene directories, masks and colour frames as PNG, meshes as
//! OBJ, truth files.
//!
//! Every error names the path it is about; the pure checks live in `crate::scene`.

mod colour_png;
mod csv;
mod mask_png;
mod obj;
mod scene_dir;
mod truth;

pub use colour_png::write_colour_png;
pub use mask_png::{read_mask_png, write_mask_png};
pub use obj::{read_obj, write_obj};
pub use scene_dir::{
    image_file, image_path, load_scene, load_scene_from, mask_file, mask_path, masks_file,
    write_scene, InMemoryScene, PreparedSceneDir, SceneDir, SceneFiles, SCENE_FILE,
};
pub use truth::{read_truth_driven, read_truth_fabric, write_truth_driven, write_truth_fabric};

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::scene::SceneError;

/// Reads a whole text file, naming it on failure.
fn read_text(path: &Path) -> Result<String, SceneError> {
    std::fs::read_to_string(path).map_err(|source| SceneError::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// Creates `path` for writing, with its parent directories, so writers can fill fresh trees.
fn create(path: &Path) -> Result<BufWriter<File>, SceneError> {
    create_parent(path)?;
    File::create(path)
        .map(BufWriter::new)
        .map_err(|source| SceneError::Write {
            path: path.to_path_buf(),
            source,
        })
}

fn create_parent(path: &Path) -> Result<(), SceneError> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => {
            std::fs::create_dir_all(dir).map_err(|source| SceneError::Write {
                path: dir.to_path_buf(),
                source,
            })
        }
        _ => Ok(()),
    }
}

/// Wraps an io error from writing `path`.
fn write_error(path: &Path) -> impl FnOnce(std::io::Error) -> SceneError + '_ {
    move |source| SceneError::Write {
        path: path.to_path_buf(),
        source,
    }
}
