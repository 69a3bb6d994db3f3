use crate::math::Vec3;
use crate::raster::BitMask;
use crate::tracks::Tracks;

use super::Scene;

/// A scene with everything its directory holds that a fit needs, loaded and checked.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneData {
    pub scene: Scene,
    /// Observed silhouettes, `masks[camera][frame]`, cameras in `scene.cameras` order.
    pub masks: Vec<Vec<BitMask>>,
    /// Observed prints, `prints[camera][frame]`, when the scene has a `[print]` table: the
    /// fit cameras' masks, and none for validation cameras.
    pub prints: Option<Vec<Vec<BitMask>>>,
    /// Known driven-point positions, `trajectories[driven][frame]`, in `scene.driven` order;
    /// `None` for a point whose motion is to be fitted.
    pub trajectories: Vec<Option<Vec<Vec3>>>,
    /// The tracks `scene.tracking` names, when it names any.
    pub tracks: Option<Tracks>,
}

impl SceneData {
    /// The observed silhouette of camera `camera` (index into `scene.cameras`) at `frame`.
    pub fn mask(&self, camera: usize, frame: u32) -> &BitMask {
        &self.masks[camera][frame as usize]
    }
}
