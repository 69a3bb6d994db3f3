use std::sync::Arc;

use crate::dynamics::{Attractor, ClothState, SimError, Simulator};
use crate::math::{Real, Vec3};
use crate::model::{Fabric, Pose};
use crate::raster::SilhouetteRenderer;
use crate::scene::Scene;

use super::{Attraction, Observations};

/// A scene's cloth run forward frame by frame: flat at rest in its initial pose at frame 0,
/// the driven points moved to given targets at each following frame, and, with an
/// [`Attraction`], each frame's tracked features pulling on the cloth, and with a silhouette
/// pull, its observed silhouettes.
#[derive(Clone, Debug)]
pub struct ForwardRun {
    sim: Simulator,
    frame_dt: Real,
    frame: u32,
    pose: Pose,
    attraction: Option<Arc<Attraction>>,
    /// The observations whose silhouettes pull on the cloth, when they ask for it.
    pull: Option<Arc<Observations>>,
    /// The last pull made: its frame, the positions it was made for, its attractors. Every
    /// trial of a frame search starts from one state, so most pulls are made once.
    last_pull: Option<(u32, Vec<Vec3>, Vec<Attractor>)>,
    /// Renders the cloth as a frame starts, for the pull.
    renderer: SilhouetteRenderer,
    /// The last frame's tracked attractors, when the tracks score (`Attraction::score`).
    scored: Vec<Attractor>,
}

/// Farthest a tracked surface point counts as being from its target in the track error, m:
/// a mismatched track (a look-alike dot of the print) then costs no more than a point lost by
/// a few centimetres.
pub const TRACK_REACH: Real = 0.05;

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
            pull: None,
            last_pull: None,
            renderer: SilhouetteRenderer::new(),
            scored: Vec::new(),
        }
    }

    /// The run with `attraction`'s tracks pulling on the cloth from the next frame on (rest
    /// anchors are placed through the pose the run started in).
    #[must_use]
    pub fn with_attraction(mut self, attraction: Option<Arc<Attraction>>) -> ForwardRun {
        self.attraction = attraction;
        self
    }

    /// The run with `observations`' silhouette pull, if they have one, acting from the next
    /// frame on.
    #[must_use]
    pub fn with_silhouette_pull(mut self, observations: &Arc<Observations>) -> ForwardRun {
        self.pull = observations
            .silhouette_pull()
            .is_some()
            .then(|| Arc::clone(observations));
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
    /// pulled by that frame's tracks and silhouettes when the run has them.
    pub fn advance(&mut self, targets: &[Vec3]) -> Result<(), SimError> {
        let frame = self.frame + 1;
        if self.attraction.is_some() || self.pull.is_some() {
            let mut attractors = Vec::new();
            if let Some(attraction) = &self.attraction {
                if attraction.scores() || attraction.pulls() {
                    let tracked = attraction.attractors(&self.sim, &self.pose, frame);
                    if attraction.scores() {
                        self.scored.clone_from(&tracked);
                    }
                    if attraction.pulls() {
                        attractors = tracked;
                    }
                }
            }
            if let Some(observations) = &self.pull {
                let positions = &self.sim.state().positions;
                let cached = self
                    .last_pull
                    .as_ref()
                    .filter(|(f, at, _)| *f == frame && at == positions);
                match cached {
                    Some((_, _, pulls)) => attractors.extend_from_slice(pulls),
                    None => {
                        let mut pulls = Vec::new();
                        observations.pull_attractors(
                            frame,
                            &self.sim,
                            &mut self.renderer,
                            &mut pulls,
                        );
                        attractors.extend_from_slice(&pulls);
                        self.last_pull = Some((frame, positions.clone(), pulls));
                    }
                }
            }
            self.sim.set_attractors(&attractors)?;
        }
        self.sim.advance_frame(self.frame_dt, targets)?;
        self.frame += 1;
        Ok(())
    }

    /// The track error of the frame the run last advanced to: the tracks' score weight times
    /// the mean distance of that frame's tracked surface points from their targets (each at
    /// most [`TRACK_REACH`]); 0 when the tracks do not score or the frame has none.
    pub fn track_error(&self) -> Real {
        let Some(attraction) = self.attraction.as_ref().filter(|a| a.scores()) else {
            return 0.0;
        };
        if self.scored.is_empty() {
            return 0.0;
        }
        let x = &self.sim.state().positions;
        let sum: Real = self
            .scored
            .iter()
            .map(|t| t.distance(x).min(TRACK_REACH))
            .sum();
        attraction.score * sum / self.scored.len() as Real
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
    run_frames(ForwardRun::new(scene, fabric, pose), scene, driven)
}

/// [`simulate_frames`] pulled, as a fit's simulations are, by the tracks and silhouettes of
/// `observations` when the scene asks for either.
pub fn simulate_observed_frames(
    scene: &Scene,
    fabric: &Fabric,
    pose: &Pose,
    driven: &[Vec<Vec3>],
    observations: &Arc<Observations>,
) -> Result<Vec<Vec<Vec3>>, SimError> {
    let run = ForwardRun::new(scene, fabric, pose)
        .with_attraction(observations.attraction().cloned())
        .with_silhouette_pull(observations);
    run_frames(run, scene, driven)
}

fn run_frames(
    mut run: ForwardRun,
    scene: &Scene,
    driven: &[Vec<Vec3>],
) -> Result<Vec<Vec<Vec3>>, SimError> {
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
