//! Scene description (`scene.toml`), its validation into a typed [`Scene`], and run results.
//!
//! Pure: text in, values out. Reading directories, masks and trajectories is `crate::io`'s job.

mod driven_point;
mod error;
mod free_param;
mod result;
mod scene;
mod scene_camera;
mod scene_data;
mod scene_file;
mod toml_location;
mod validate;

#[cfg(test)]
mod tests;

pub use driven_point::DrivenPoint;
pub use error::SceneError;
pub use free_param::FreeParam;
pub use result::{CameraScore, FrameResult, RunResult};
pub use scene::{InitialPose, Scene};
pub use scene_camera::{CameraUse, SceneCamera};
pub use scene_data::SceneData;

pub(crate) use toml_location::parse_error;
