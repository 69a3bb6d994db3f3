use std::sync::{Arc, Mutex};

use crate::math::{Real, Vec3};
use crate::model::{ClothGrid, Pose};
use crate::raster::{BitMask, ObservedMask, PrintMap, PrintRenderer, RasterError};

use super::{FrameScorer, Observations};

/// A scene's observed prints, prepared for scoring, and the print maps read off them.
#[derive(Debug)]
pub(super) struct ObservedPrints {
    pub(super) weight: Real,
    /// `masks[camera][frame]`; empty for validation cameras.
    pub(super) masks: Vec<Vec<ObservedMask>>,
    /// The last pose's map: every trial of a fit but the pose estimate's starts from one pose.
    map: Mutex<Option<(Pose, Arc<PrintMap>)>>,
}

impl ObservedPrints {
    pub(super) fn new(weight: Real, masks: &[Vec<BitMask>]) -> ObservedPrints {
        ObservedPrints {
            weight,
            masks: masks
                .iter()
                .map(|frames| frames.iter().cloned().map(ObservedMask::new).collect())
                .collect(),
            map: Mutex::new(None),
        }
    }
}

impl Observations {
    /// The print of a cloth that lay flat in `pose` at frame 0, read off the fit cameras' frame
    /// 0; `None` when the scene has no `[print]`.
    pub fn print_map(&self, grid: &ClothGrid, pose: &Pose) -> Option<Arc<PrintMap>> {
        let prints = self.prints.as_ref()?;
        Some(self.read_print_map(prints, grid, pose))
    }

    fn read_print_map(
        &self,
        prints: &ObservedPrints,
        grid: &ClothGrid,
        pose: &Pose,
    ) -> Arc<PrintMap> {
        let mut last = prints.map.lock().unwrap_or_else(|p| p.into_inner());
        if let Some((_, map)) = last.as_ref().filter(|(at, _)| at == pose) {
            return Arc::clone(map);
        }
        let origin = Vec3::from(pose.origin);
        let (u_axis, v_axis) = (pose.u_axis() * grid.width, pose.v_axis() * grid.height);
        let views: Vec<_> = self
            .fit_cameras()
            .filter_map(|c| {
                let print = prints.masks[c].first()?;
                Some((&self.cameras[c], self.masks[c][0].mask(), print.mask()))
            })
            .collect();
        let map = Arc::new(PrintMap::read(views.iter().copied(), |u, v| {
            origin + u_axis * u + v_axis * v
        }));
        *last = Some((*pose, Arc::clone(&map)));
        map
    }
}

/// Scores a simulated cloth's print against the observed prints.
#[derive(Clone, Debug)]
pub(super) struct PrintScorer {
    observations: Arc<Observations>,
    grid: ClothGrid,
    pose: Pose,
    /// Read on first use: a pose trial's evaluator scores frame 0 alone, with no print.
    map: Option<Arc<PrintMap>>,
    uvs: Vec<(Real, Real)>,
    /// The triangles of `grid`'s mesh, shared with the silhouette scorer.
    triangles: Arc<[[u32; 3]]>,
    renderer: PrintRenderer,
}

impl PrintScorer {
    /// A scorer for a cloth on `grid` (whose mesh is `triangles`) that lay flat in `pose`, or
    /// `None` when the scene has no print.
    pub(super) fn new(
        observations: &Arc<Observations>,
        grid: &ClothGrid,
        pose: &Pose,
        triangles: Arc<[[u32; 3]]>,
    ) -> Option<PrintScorer> {
        observations.prints.as_ref()?;
        Some(PrintScorer {
            observations: Arc::clone(observations),
            grid: grid.clone(),
            pose: *pose,
            map: None,
            uvs: grid.uvs(),
            triangles,
            renderer: PrintRenderer::new(),
        })
    }

    /// The fit cameras' silhouette error and the print error (the weight times the print's
    /// XOR per observed print pixel, summed over the fit cameras) of `positions` at `frame`.
    /// A camera's silhouette is the print's own coverage, which is the silhouette
    /// rasteriser's to the pixel, so each view is rasterised once; a camera with no print at
    /// `frame` is rendered by `silhouettes`.
    pub(super) fn errors(
        &mut self,
        frame: u32,
        positions: &[Vec3],
        silhouettes: &mut FrameScorer,
    ) -> Result<(Real, Real), RasterError> {
        let obs = Arc::clone(&self.observations);
        let Some(prints) = obs.prints.as_ref() else {
            return Ok((silhouettes.fit_error(frame, positions)?, 0.0));
        };
        let map = Arc::clone(
            self.map
                .get_or_insert_with(|| obs.read_print_map(prints, &self.grid, &self.pose)),
        );
        let (mut silhouette_sum, mut print_sum) = (0.0, 0.0);
        for c in obs.fit_cameras() {
            let Some(observed_print) = prints.masks[c].get(frame as usize) else {
                silhouette_sum += silhouettes
                    .score_camera(c, frame, positions)?
                    .normalised_xor;
                continue;
            };
            let (simulated, bbox) =
                self.renderer
                    .render(&obs.cameras[c], positions, &self.uvs, &self.triangles, &map);
            let score = observed_print.score(simulated, &bbox)?;
            print_sum += score.normalised_xor(observed_print.area());
            silhouette_sum += obs
                .score_silhouette(c, frame, self.renderer.coverage(), &bbox)?
                .normalised_xor;
        }
        Ok((silhouette_sum, prints.weight * print_sum))
    }
}
