//! Scene description (`scene.toml`), its validation into a typed [`Scene`], and run results.
//!
//! Pure: text in, values out. Reading directories, masks and trajectories is `crate::io`'s job.
//!
//! ```
//! use std::path::Path;
//! use clothfit_cloth::scene::{InitialPose, Scene};
//!
//! let text = r#"
//! [scene]
//! name = "drop"
//! fps = 25.0
//! frames = 10
//! [cloth]
//! size = [1.0, 1.0]
//! resolution = [10, 10]
//! initial = "estimate"
//! [[camera]]
//! name = "cam0"
//! image_size = [640, 480]
//! K = [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]
//! R = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
//! t = [-0.5, -0.5, 3.0]
//! "#;
//! let scene = Scene::from_toml_str(text, Path::new("scene.toml")).unwrap();
//! assert_eq!(scene.initial, InitialPose::Estimate);
//! assert_eq!(Scene::from_toml_str(&scene.to_toml_string(), Path::new("copy")).unwrap(), scene);
//!
//! let typo = text.replace("fps", "fsp");
//! let err = Scene::from_toml_str(&typo, Path::new("scene.toml")).unwrap_err();
//! assert!(err.to_string().contains("unknown field `fsp`"));
//! ```

mod driven_point;
mod error;
mod free_param;
mod print_settings;
mod result;
#[allow(clippy::module_inception)] // one main type per file, named after it
mod scene;
mod scene_camera;
mod scene_data;
mod scene_file;
mod silhouette_pull;
mod toml_location;
mod tracking_settings;
mod validate;

#[cfg(test)]
mod tests;

pub use driven_point::DrivenPoint;
pub use error::SceneError;
pub use free_param::FreeParam;
pub use print_settings::PrintSettings;
pub use result::{CameraScore, FrameResult, RunResult};
pub use scene::{InitialPose, Scene};
pub use scene_camera::{CameraUse, SceneCamera};
pub use scene_data::SceneData;
pub use silhouette_pull::SilhouettePull;
pub use tracking_settings::TrackingSettings;

pub(crate) use toml_location::parse_error;
