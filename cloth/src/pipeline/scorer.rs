use crate::math::{Real, Vec3};
use crate::raster::{BitMask, MaskScore, ObservedMask, RasterError, SilhouetteRenderer};
use crate::scene::{CameraUse, SceneData};

/// Scores simulated cloth against a scene's observed silhouettes: renders the mesh through each
/// camera and compares it with that camera's mask, inside their bounding boxes only.
#[derive(Clone, Debug)]
pub struct FrameScorer {
    triangles: Vec<[u32; 3]>,
    /// `observed[camera][frame]`.
    observed: Vec<Vec<ObservedMask>>,
    usage: Vec<CameraUse>,
    cameras: Vec<crate::camera::Camera>,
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
        let scene = &data.scene;
        FrameScorer {
            triangles: scene.grid.triangles(),
            observed: data
                .masks
                .iter()
                .map(|frames| frames.iter().cloned().map(ObservedMask::new).collect())
                .collect(),
            usage: scene.cameras.iter().map(|c| c.usage).collect(),
            cameras: scene.cameras.iter().map(|c| c.camera.clone()).collect(),
            renderer: SilhouetteRenderer::new(),
        }
    }

    /// The mesh's triangles.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Scores `positions` at `frame` in every camera, in scene order.
    pub fn score(
        &mut self,
        frame: u32,
        positions: &[Vec3],
    ) -> Result<Vec<CameraFrameScore>, RasterError> {
        (0..self.cameras.len())
            .map(|c| self.score_camera(c, frame, positions))
            .collect()
    }

    /// Scores `positions` at `frame` in camera `camera`.
    pub fn score_camera(
        &mut self,
        camera: usize,
        frame: u32,
        positions: &[Vec3],
    ) -> Result<CameraFrameScore, RasterError> {
        let observed = &self.observed[camera][frame as usize];
        let (mask, bbox) = self
            .renderer
            .render(&self.cameras[camera], positions, &self.triangles);
        let score = observed.score(mask, &bbox)?;
        Ok(CameraFrameScore {
            score,
            normalised_xor: score.normalised_xor(observed.area()),
            usage: self.usage[camera],
        })
    }

    /// Renders `positions` through camera `camera` into a fresh full mask.
    pub fn render(&mut self, camera: usize, positions: &[Vec3]) -> BitMask {
        self.renderer
            .render(&self.cameras[camera], positions, &self.triangles)
            .0
            .clone()
    }

    /// The observed silhouette of `camera` at `frame`.
    pub fn observed(&self, camera: usize, frame: u32) -> &ObservedMask {
        &self.observed[camera][frame as usize]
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
