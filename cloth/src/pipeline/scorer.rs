use std::sync::Arc;

use crate::camera::Camera;
use crate::dynamics::{Attractor, Simulator};
use crate::math::{Real, Vec3};
use crate::model::ClothGrid;
use crate::raster::{BitMask, MaskScore, ObservedMask, PixelBox, RasterError, SilhouetteRenderer};
use crate::scene::{CameraUse, SceneData, SilhouettePull};

use super::print_scorer::ObservedPrints;
use super::silhouette_pull::{particle_triangles, pull_attractors, strays, ParticleTriangle};
use super::Attraction;

/// A scene's cameras and observed silhouettes, prepared for scoring (bounding boxes and areas
/// precomputed) and shared between scorers, and its tracks when it has any.
#[derive(Debug)]
pub struct Observations {
    pub(super) triangles: Arc<[[u32; 3]]>,
    /// Particles of the scene's cloth.
    particles: usize,
    pub(super) cameras: Vec<Camera>,
    usage: Vec<CameraUse>,
    /// `masks[camera][frame]`.
    pub(super) masks: Vec<Vec<ObservedMask>>,
    attraction: Option<Arc<Attraction>>,
    silhouette_pull: Option<SilhouettePull>,
    /// For each particle, a triangle and weights that put a surface point on it.
    particle_triangles: Vec<ParticleTriangle>,
    /// The fit cameras' prints, when the scene scores them.
    pub(super) prints: Option<ObservedPrints>,
}

impl Observations {
    /// Prepares `data`'s masks.
    pub fn new(data: &SceneData) -> Observations {
        let scene = &data.scene;
        Observations {
            triangles: scene.grid.triangles().into(),
            particles: scene.grid.len(),
            cameras: scene.cameras.iter().map(|c| c.camera.clone()).collect(),
            usage: scene.cameras.iter().map(|c| c.usage).collect(),
            masks: data
                .masks
                .iter()
                .map(|frames| frames.iter().cloned().map(ObservedMask::new).collect())
                .collect(),
            attraction: Attraction::of(data).map(Arc::new),
            silhouette_pull: scene.silhouette_pull,
            particle_triangles: if scene.silhouette_pull.is_some() {
                particle_triangles(scene.grid.len(), &scene.grid.triangles())
            } else {
                Vec::new()
            },
            prints: scene
                .print
                .as_ref()
                .zip(data.prints.as_ref())
                .map(|(print, masks)| ObservedPrints::new(print.weight, masks)),
        }
    }

    /// How the observed silhouettes pull on the cloth, if the scene asks them to.
    pub fn silhouette_pull(&self) -> Option<&SilhouettePull> {
        self.silhouette_pull.as_ref()
    }

    /// Appends to `attractors` the silhouette pull of `frame` on the cloth of `sim` as the
    /// frame starts: one attractor per particle and fit camera that sees it off the observed
    /// silhouette of the frame that state belongs to, `frame − 1` (against `frame`'s, cloth
    /// that moves would be pulled ahead of its motion, the true motion too), further than
    /// off its own silhouette as `renderer` draws it. Nothing without a pull, or past the
    /// observations.
    pub fn pull_attractors(
        &self,
        frame: u32,
        sim: &Simulator,
        renderer: &mut SilhouetteRenderer,
        attractors: &mut Vec<Attractor>,
    ) {
        let Some(pull) = &self.silhouette_pull else {
            return;
        };
        let positions = &sim.state().positions;
        for c in self.fit_cameras() {
            let Some(observed) = self.masks[c].get(frame.saturating_sub(1) as usize) else {
                continue;
            };
            let camera = &self.cameras[c];
            let strays = strays(pull, camera, observed.mask(), positions);
            // A cloth on the silhouette needs no render.
            if strays.is_empty() {
                continue;
            }
            let (simulated, _) = renderer.render(camera, positions, &self.triangles);
            pull_attractors(
                pull,
                camera,
                simulated,
                &strays,
                positions,
                sim.masses(),
                &self.particle_triangles,
                attractors,
            );
        }
    }

    /// The tracks that pull on the cloth while it is simulated, if the scene has any.
    pub fn attraction(&self) -> Option<&Arc<Attraction>> {
        self.attraction.as_ref()
    }

    /// Whether the scene's print scores in the fit error (it has a `[print]`).
    pub fn has_print(&self) -> bool {
        self.prints.is_some()
    }

    /// Indices of the cameras the fit uses.
    pub fn fit_cameras(&self) -> impl Iterator<Item = usize> + '_ {
        self.usage
            .iter()
            .enumerate()
            .filter(|(_, u)| **u == CameraUse::Fit)
            .map(|(c, _)| c)
    }

    /// Number of cameras.
    pub fn cameras(&self) -> usize {
        self.cameras.len()
    }

    /// The observed silhouette of `camera` at `frame`, or an error when the observations
    /// have no such camera or frame.
    pub fn observed(&self, camera: usize, frame: u32) -> Result<&ObservedMask, RasterError> {
        self.masks
            .get(camera)
            .and_then(|masks| masks.get(frame as usize))
            .ok_or(RasterError::NoObservation { camera, frame })
    }

    /// Scores a rendered silhouette (`mask`, its set pixels within `bbox`) against the one
    /// `camera` observed at `frame`.
    pub fn score_silhouette(
        &self,
        camera: usize,
        frame: u32,
        mask: &BitMask,
        bbox: &PixelBox,
    ) -> Result<CameraFrameScore, RasterError> {
        let observed = self.observed(camera, frame)?;
        let score = observed.score(mask, bbox)?;
        Ok(CameraFrameScore {
            score,
            normalised_xor: score.normalised_xor(observed.area()),
            usage: self.usage[camera],
        })
    }
}

/// Scores simulated cloth against a scene's observed silhouettes: renders the mesh through each
/// camera and compares it with that camera's mask, inside their bounding boxes only. Each
/// scorer owns its render buffers; clones share the observations.
#[derive(Clone, Debug)]
pub struct FrameScorer {
    observations: Arc<Observations>,
    /// The scored mesh's triangles: the scene's, or a coarser cloth's (see [`Self::for_grid`]).
    triangles: Arc<[[u32; 3]]>,
    renderer: SilhouetteRenderer,
}

/// One camera's score on one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraFrameScore {
    pub score: MaskScore,
    /// XOR pixels over the observed silhouette's pixels.
    pub normalised_xor: Real,
    pub usage: CameraUse,
}

impl FrameScorer {
    /// A scorer for `data`'s cameras and masks.
    pub fn new(data: &SceneData) -> FrameScorer {
        FrameScorer::shared(Arc::new(Observations::new(data)))
    }

    /// A scorer over observations prepared once.
    pub fn shared(observations: Arc<Observations>) -> FrameScorer {
        FrameScorer {
            triangles: Arc::clone(&observations.triangles),
            observations,
            renderer: SilhouetteRenderer::new(),
        }
    }

    /// The scorer for a cloth on `grid` (a coarser one than the scene's, in a coarse search),
    /// whose particles the scene's triangles would join wrongly.
    #[must_use]
    pub fn for_grid(mut self, grid: &ClothGrid) -> FrameScorer {
        if grid.len() != self.observations.particles {
            self.triangles = grid.triangles().into();
        }
        self
    }

    /// The observations scored against.
    pub fn observations(&self) -> &Arc<Observations> {
        &self.observations
    }

    /// The mesh's triangles.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The mesh's triangles, to share with another renderer of the same mesh.
    pub(super) fn shared_triangles(&self) -> Arc<[[u32; 3]]> {
        Arc::clone(&self.triangles)
    }

    /// Scores `positions` at `frame` in every camera, in scene order.
    pub fn score(
        &mut self,
        frame: u32,
        positions: &[Vec3],
    ) -> Result<Vec<CameraFrameScore>, RasterError> {
        (0..self.observations.cameras())
            .map(|c| self.score_camera(c, frame, positions))
            .collect()
    }

    /// The fit error of `positions` at `frame`: normalised XOR summed over the fit cameras only
    /// (validation cameras are not even rendered).
    pub fn fit_error(&mut self, frame: u32, positions: &[Vec3]) -> Result<Real, RasterError> {
        let observations = Arc::clone(&self.observations);
        observations
            .fit_cameras()
            .map(|c| {
                self.score_camera(c, frame, positions)
                    .map(|s| s.normalised_xor)
            })
            .sum()
    }

    /// Scores `positions` at `frame` in camera `camera`.
    pub fn score_camera(
        &mut self,
        camera: usize,
        frame: u32,
        positions: &[Vec3],
    ) -> Result<CameraFrameScore, RasterError> {
        let obs = &self.observations;
        let (mask, bbox) = self
            .renderer
            .render(&obs.cameras[camera], positions, &self.triangles);
        obs.score_silhouette(camera, frame, mask, &bbox)
    }

    /// Renders `positions` through camera `camera` into a fresh full mask.
    pub fn render(&mut self, camera: usize, positions: &[Vec3]) -> BitMask {
        let obs = &self.observations;
        self.renderer
            .render(&obs.cameras[camera], positions, &self.triangles)
            .0
            .clone()
    }
}

/// The fit error of a frame: the normalised XOR summed over the fit cameras.
pub fn fit_error(scores: &[CameraFrameScore]) -> Real {
    scores
        .iter()
        .filter(|s| s.usage == CameraUse::Fit)
        .map(|s| s.normalised_xor)
        .sum()
}
