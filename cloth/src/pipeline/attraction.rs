use crate::dynamics::{Attractor, Simulator};
use crate::math::Real;
use crate::model::Pose;
use crate::scene::SceneData;
use crate::tracks::{frame_attractors, AttractorSettings, Tracks};

/// A scene's tracks and how they pull: what sets each frame's attractors while the scene is
/// simulated for a fit or its result.
#[derive(Clone, Debug, PartialEq)]
pub struct Attraction {
    pub tracks: Tracks,
    pub settings: AttractorSettings,
    /// The weight of the tracks' distance in each frame's fit error, per metre (0: none).
    pub score: Real,
}

impl Attraction {
    /// The attraction `data` asks for: `None` without a `[tracking]` table, so that untracked
    /// scenes take no attractor code path at all.
    pub fn of(data: &SceneData) -> Option<Attraction> {
        let tracking = data.scene.tracking.as_ref()?;
        let tracks = data.tracks.clone()?;
        Some(Attraction {
            tracks,
            settings: tracking.attractor,
            score: tracking.score,
        })
    }

    /// Whether the tracks pull on the cloth: a zero stiffness pulls on nothing, and then no
    /// attractor enters the simulation.
    pub fn pulls(&self) -> bool {
        self.settings.stiffness > 0.0
    }

    /// Whether the tracks count in the fit error.
    pub fn scores(&self) -> bool {
        self.score > 0.0
    }

    /// The attractors of `frame` for `sim`, which holds the state the frame starts from (so
    /// previous-ray anchors are cast against the cloth of frame − 1); the cloth lay flat in
    /// `pose` at frame 0.
    pub fn attractors(&self, sim: &Simulator, pose: &Pose, frame: u32) -> Vec<Attractor> {
        let observations = self.tracks.frame(frame);
        frame_attractors(sim, sim.grid(), pose, observations, &self.settings)
    }
}
