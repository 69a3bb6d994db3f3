use serde::{Deserialize, Serialize};

use crate::camera::Camera;

/// What a camera's silhouettes are for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraUse {
    /// Its silhouettes enter the fit's error. The default.
    #[default]
    Fit,
    /// A held-out view: scored in results, never seen by the fit.
    Validate,
}

impl CameraUse {
    /// True for [`CameraUse::Fit`]; lets serde skip the default when writing results.
    pub fn is_fit(&self) -> bool {
        *self == CameraUse::Fit
    }
}

/// A named, validated camera of a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneCamera {
    /// Unique within the scene; also the directory name under `masks/`.
    pub name: String,
    pub camera: Camera,
    /// `use` in the file.
    pub usage: CameraUse,
}
