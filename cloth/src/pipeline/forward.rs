use crate::dynamics::{ClothState, SimError, Simulator};
use crate::math::{Real, Vec3};
use crate::model::{Fabric, Pose};
use crate::scene::Scene;

/// A scene's cloth run forward frame by frame: flat at rest in its initial pose at frame 0,
/// the driven points moved to given targets at each following frame.
#[derive(Clone, Debug)]
pub struct ForwardRun {
    sim: Simulator,
    frame_dt: Real,
    frame: u32,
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
        }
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

    /// Advances to the next frame with the driven points at `targets` (in `scene.driven` order).
    pub fn advance(&mut self, targets: &[Vec3]) -> Result<(), SimError> {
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
    let mut run = ForwardRun::new(scene, fabric, pose);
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
