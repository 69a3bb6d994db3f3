use std::sync::Arc;

use crate::dynamics::{ClothState, SimError};
use crate::math::{Real, Vec3};
use crate::model::{Fabric, Pose};
use crate::raster::RasterError;
use crate::scene::Scene;

use super::print_scorer::PrintScorer;
use super::{ForwardRun, FrameScorer, Observations};

/// Why a candidate could not be scored.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EvaluationError {
    #[error(transparent)]
    Simulation(#[from] SimError),
    #[error(transparent)]
    Raster(#[from] RasterError),
}

/// The inner fit's unit of work: simulate one frame from a given state with candidate driven
/// targets and score the result in the fit cameras. One per thread; clones share the
/// observations.
#[derive(Clone, Debug)]
pub struct FrameEvaluator {
    run: ForwardRun,
    scorer: FrameScorer,
    /// Scores the print, when the scene has one.
    print: Option<PrintScorer>,
}

impl FrameEvaluator {
    /// An evaluator for `scene` made of `fabric`, whose cloth lay flat in `pose` at frame 0
    /// (where the tracks' rest anchors are, when the observations hold tracks).
    pub fn new(
        scene: &Scene,
        fabric: &Fabric,
        pose: &Pose,
        observations: Arc<Observations>,
    ) -> FrameEvaluator {
        let run = ForwardRun::new(scene, fabric, pose)
            .with_attraction(observations.attraction().cloned())
            .with_silhouette_pull(&observations);
        let scorer = FrameScorer::shared(Arc::clone(&observations)).for_grid(&scene.grid);
        FrameEvaluator {
            run,
            print: PrintScorer::new(&observations, &scene.grid, pose, scorer.shared_triangles()),
            scorer,
        }
    }

    /// The evaluator with the tracks of its observations left out: the cloth is pulled by
    /// their silhouettes when they ask for it, never by their tracks.
    #[must_use]
    pub fn without_tracks(mut self) -> FrameEvaluator {
        self.run = self.run.with_attraction(None);
        self
    }

    /// The evaluator with the print of its observations left out of the fit error.
    #[must_use]
    pub fn without_print(mut self) -> FrameEvaluator {
        self.print = None;
        self
    }

    /// Simulates from `start` (the state at frame `frame − 1`) to `frame` with the driven
    /// points at `targets` (and frame `frame`'s tracks pulling), and returns the fit error
    /// there: the fit cameras' silhouette error plus, when the scene has a `[print]`, the
    /// print error, and when the tracks score, the track error ([`ForwardRun::track_error`]). The reached state is then [`FrameEvaluator::state`].
    pub fn evaluate(
        &mut self,
        frame: u32,
        start: &ClothState,
        targets: &[Vec3],
    ) -> Result<Real, EvaluationError> {
        self.run.restore(frame.saturating_sub(1), start);
        self.run.advance(targets)?;
        let positions = &self.run.state().positions;
        let (silhouettes, print) = match &mut self.print {
            Some(print) => print.errors(frame, positions, &mut self.scorer)?,
            None => (self.scorer.fit_error(frame, positions)?, 0.0),
        };
        Ok(silhouettes + print + self.run.track_error())
    }

    /// The fit error of the flat cloth in `pose` at frame 0.
    pub fn pose_error(&mut self, scene: &Scene, pose: &Pose) -> Result<Real, EvaluationError> {
        let positions = scene.grid.flat_positions(pose);
        Ok(self.scorer.fit_error(0, &positions)?)
    }

    /// The state the last evaluation reached.
    pub fn state(&self) -> &ClothState {
        self.run.state()
    }

    /// The scorer, for full per-camera scores of final results.
    pub fn scorer(&mut self) -> &mut FrameScorer {
        &mut self.scorer
    }
}
