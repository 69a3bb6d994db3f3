use std::sync::Arc;

use crate::dynamics::{ClothState, SimError, Simulator};
use crate::math::{Real, Vec3};
use crate::model::{Fabric, Pose};
use crate::scene::Scene;

use super::Attraction;

/// A scene's cloth run forward frame by frame: flat at rest in its initial pose at frame 0,
/// the driven points moved to given targets at each following frame, and, with an
/// [`Attraction`], each frame's tracked features pulling on the cloth.
#[derive(Clone, Debug)]
pub struct ForwardRun {
    sim: Simulator,
    frame_dt: Real,
    frame: u32,
    pose: Pose,
    attraction: Option<Arc<Attraction>>,
}

impl ForwardRun {
    /// Starts `scene` with `fabric`, the cloth flat in `pose`.
    pub fn new(scene: &Scene, fabric: &Fabric, pose: &Pose) -> ForwardRun {
        let driven: Vec<usize> = scene.driven.iter().map(|d| d.index).collect();
        let mut sim = Simulator::new(&scene.grid, fabric, &scene.sim, scene.gravity, &driven);
        sim.set_state(&ClothState::at_rest(scene.grid.flat_positions(pose)));
        ForwardRun {
            sim,
            frame_dt: 1.0 / scene.fps,
            frame: 0,
            pose: *pose,
            attraction: None,
        }
    }

    /// The run with `attraction`'s tracks pulling on the cloth from the next frame on (rest
    /// anchors are placed through the pose the run started in).
    #[must_use]
    pub fn with_attraction(mut self, attraction: Option<Arc<Attraction>>) -> ForwardRun {
        self.attraction = attraction;
        self
    }

    /// The frame the state belongs to.
    pub fn frame(&self) -> u32 {
        self.frame
    }

    /// The cloth at the current frame.
    pub fn state(&self) -> &ClothState {
        self.sim.state()
    }

    /// The simulator, for its counters and energy.
    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }

    /// Continues from `state` as frame `frame`.
    pub fn restore(&mut self, frame: u32, state: &ClothState) {
        self.sim.set_state(state);
        self.frame = frame;
    }

    /// Advances to the next frame with the driven points at `targets` (in `scene.driven` order),
    /// pulled by that frame's tracks when the run has any.
    pub fn advance(&mut self, targets: &[Vec3]) -> Result<(), SimError> {
        if let Some(attraction) = &self.attraction {
            attraction.apply(&mut self.sim, &self.pose, self.frame + 1)?;
        }
        self.sim.advance_frame(self.frame_dt, targets)?;
        self.frame += 1;
        Ok(())
    }
}

/// Positions of every frame of `scene` when its driven points follow `driven[frame][point]`
/// (frame 0's entries are ignored: the cloth starts at rest).
pub fn simulate_frames(
    scene: &Scene,
    fabric: &Fabric,
    pose: &Pose,
    driven: &[Vec<Vec3>],
) -> Result<Vec<Vec<Vec3>>, SimError> {
    simulate_tracked_frames(scene, fabric, pose, driven, None)
}

/// [`simulate_frames`] with `attraction`'s tracks pulling on the cloth.
pub fn simulate_tracked_frames(
    scene: &Scene,
    fabric: &Fabric,
    pose: &Pose,
    driven: &[Vec<Vec3>],
    attraction: Option<Arc<Attraction>>,
) -> Result<Vec<Vec<Vec3>>, SimError> {
    let mut run = ForwardRun::new(scene, fabric, pose).with_attraction(attraction);
    let mut frames = Vec::with_capacity(scene.frames as usize);
    frames.push(run.state().positions.clone());
    for targets in driven.iter().take(scene.frames as usize).skip(1) {
        run.advance(targets)?;
        frames.push(run.state().positions.clone());
    }
    Ok(frames)
}

/// Renders every frame through every camera: `masks[camera][frame]`.
pub fn render_masks(scene: &Scene, frames: &[Vec<Vec3>]) -> Vec<Vec<crate::raster::BitMask>> {
    let triangles = scene.grid.triangles();
    let mut renderer = crate::raster::SilhouetteRenderer::new();
    scene
        .cameras
        .iter()
        .map(|c| {
            frames
                .iter()
                .map(|positions| renderer.render(&c.camera, positions, &triangles).0.clone())
                .collect()
        })
        .collect()
}
