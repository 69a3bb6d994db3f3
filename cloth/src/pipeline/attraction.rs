use crate::dynamics::{Attractor, Simulator};
use crate::model::Pose;
use crate::scene::SceneData;
use crate::tracks::{frame_attractors, AttractorSettings, Tracks};

/// A scene's tracks and how they pull: what sets each frame's attractors while the scene is
/// simulated for a fit or its result.
#[derive(Clone, Debug, PartialEq)]
pub struct Attraction {
    pub tracks: Tracks,
    pub settings: AttractorSettings,
}

impl Attraction {
    /// The attraction `data` asks for: `None` without a `[tracking]` table, so that untracked
    /// scenes take no attractor code path at all.
    pub fn of(data: &SceneData) -> Option<Attraction> {
        let settings = data.scene.tracking.as_ref()?.attractor;
        let tracks = data.tracks.clone()?;
        Some(Attraction { tracks, settings })
    }

    /// The attractors of `frame` for `sim`, which holds the state the frame starts from (so
    /// previous-ray anchors are cast against the cloth of frame − 1); the cloth lay flat in
    /// `pose` at frame 0.
    pub fn attractors(&self, sim: &Simulator, pose: &Pose, frame: u32) -> Vec<Attractor> {
        let observations = self.tracks.frame(frame);
        frame_attractors(sim, sim.grid(), pose, observations, &self.settings)
    }
}
