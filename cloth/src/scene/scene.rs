use std::path::Path;

use crate::dynamics::SimParams;
use crate::math::{Real, Vec3};
use crate::model::{ClothGrid, Fabric, Pose};

use super::scene_file::SceneFile;
use super::toml_location::parse_error;
use super::{DrivenPoint, FreeParam, SceneCamera, SceneError, SilhouettePull, TrackingSettings};

/// How the cloth lies at frame 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InitialPose {
    /// Given by the scene (`origin`, `yaw_deg`).
    Known(Pose),
    /// To be found from the frame-0 silhouettes (`initial = "estimate"`).
    Estimate,
}

/// A validated `scene.toml`: every value is finite and in range, names are unique, and the
/// cloth (when its pose is known) starts in front of every camera.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub name: String,
    /// Frames per second; frame f is at time f / fps.
    pub fps: Real,
    /// Frames 0..frames-1 are used (≥ 1).
    pub frames: u32,
    /// m/s². Default (0, −9.81, 0).
    pub gravity: Vec3,
    pub grid: ClothGrid,
    pub initial: InitialPose,
    /// Fixed parameter values, `[fabric]` over the defaults. A free parameter keeps its value
    /// here too (checked like the others), which a fit may use as a start point.
    pub fabric: Fabric,
    /// Free parameters in `FabricParam::ALL` order.
    pub free: Vec<FreeParam>,
    /// In `[[driven]]` order.
    pub driven: Vec<DrivenPoint>,
    /// In `[[camera]]` order; at least one has `use = "fit"`.
    pub cameras: Vec<SceneCamera>,
    pub sim: SimParams,
    /// `[tracking]`: tracks that pull on the cloth while it is simulated; `None` (no table)
    /// simulates without attractors.
    pub tracking: Option<TrackingSettings>,
    /// `[silhouette_pull]`: cloth the fit cameras see off their silhouettes is pulled back
    /// toward them while it is simulated; `None` (no table) simulates without.
    pub silhouette_pull: Option<SilhouettePull>,
}

impl Scene {
    /// Parses and validates the text of a `scene.toml`; `file` only names it in errors.
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Scene, SceneError> {
        let raw: SceneFile = toml::from_str(text).map_err(|e| parse_error(text, file, &e))?;
        raw.validate(file)
    }

    /// The scene as `scene.toml` text that [`Scene::from_toml_str`] reads back to an equal
    /// scene (floats are written shortest-round-trip, so exactly).
    pub fn to_toml_string(&self) -> String {
        let raw = SceneFile::from(self);
        // Every field is a plain number, string, array or table, which TOML can always express.
        toml::to_string(&raw).expect("a scene file is always representable as TOML")
    }
}
