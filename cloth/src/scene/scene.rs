use std::path::Path;

use crate::dynamics::SimParams;
use crate::math::{Real, Vec3};
use crate::model::{ClothGrid, Fabric, Pose};

use super::scene_file::SceneFile;
use super::toml_location::parse_error;
use super::{
    DrivenPoint, FreeParam, PrintSettings, SceneCamera, SceneError, SilhouettePull,
    TrackingSettings,
};

/// How the cloth lies at frame 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InitialPose {
    /// Given by the scene (`origin`, `yaw_deg`).
    Known(Pose),
    /// To be found from the frame-0 silhouettes (`initial = "estimate"`).
    Estimate,
}

/// A validated `scene.toml`: every value is finite and in range, names are unique, and the
/// cloth (when its pose is known) starts in front of every camera.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub name: String,
    /// Frames per second; frame f is at time f / fps.
    pub fps: Real,
    /// Frames 0..frames-1 are used (≥ 1).
    pub frames: u32,
    /// m/s². Default (0, −9.81, 0).
    pub gravity: Vec3,
    pub grid: ClothGrid,
    pub initial: InitialPose,
    /// Fixed parameter values, `[fabric]` over the defaults. A free parameter keeps its value
    /// here too (checked like the others), which a fit may use as a start point.
    pub fabric: Fabric,
    /// Free parameters in `FabricParam::ALL` order.
    pub free: Vec<FreeParam>,
    /// In `[[driven]]` order.
    pub driven: Vec<DrivenPoint>,
    /// In `[[camera]]` order; at least one has `use = "fit"`.
    pub cameras: Vec<SceneCamera>,
    pub sim: SimParams,
    /// `[tracking]`: tracks that pull on the cloth while it is simulated; `None` (no table)
    /// simulates without attractors.
    pub tracking: Option<TrackingSettings>,
    /// `[silhouette_pull]`: cloth the fit cameras see off their silhouettes is pulled back
    /// toward them while it is simulated; `None` (no table) simulates without.
    pub silhouette_pull: Option<SilhouettePull>,
    /// `[print]`: the print the fit cameras saw scores in the fit error; `None` (no table)
    /// scores the silhouettes alone.
    pub print: Option<PrintSettings>,
}

impl Scene {
    /// Parses and validates the text of a `scene.toml`; `file` only names it in errors.
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Scene, SceneError> {
        let raw: SceneFile = toml::from_str(text).map_err(|e| parse_error(text, file, &e))?;
        raw.validate(file)
    }

    /// The scene on a cloth of at most `max_side` particles along each side, the grid's
    /// aspect kept and each driven point moved to the particle nearest its place on the cloth;
    /// `None` when the grid is no larger already, or when two driven points would share a
    /// particle. Fabric parameters are resolution independent, so the coarse cloth moves
    /// nearly as the scene's does, at a fraction of the cost of a step.
    pub fn coarsened(&self, max_side: usize) -> Option<Scene> {
        let (nu, nv) = (self.grid.nu, self.grid.nv);
        let side = max_side.max(2);
        if nu.max(nv) <= side {
            return None;
        }
        let scale = side as Real / nu.max(nv) as Real;
        let shrink = |n: usize| ((n as Real * scale).round() as usize).clamp(2, n);
        let grid = ClothGrid::new(shrink(nu), shrink(nv), self.grid.width, self.grid.height);
        let nearest = |k: usize, from: usize, to: usize| {
            (k as Real * (to - 1) as Real / (from - 1) as Real).round() as usize
        };
        let mut driven: Vec<DrivenPoint> = Vec::with_capacity(self.driven.len());
        for d in &self.driven {
            let particle = (
                nearest(d.particle.0, nu, grid.nu),
                nearest(d.particle.1, nv, grid.nv),
            );
            if driven.iter().any(|p| p.particle == particle) {
                return None;
            }
            driven.push(DrivenPoint {
                particle,
                index: grid.index(particle.0, particle.1),
                trajectory: d.trajectory.clone(),
            });
        }
        Some(Scene {
            grid,
            driven,
            ..self.clone()
        })
    }

    /// The scene as `scene.toml` text that [`Scene::from_toml_str`] reads back to an equal
    /// scene (floats are written shortest-round-trip, so exactly).
    pub fn to_toml_string(&self) -> String {
        let raw = SceneFile::from(self);
        // Every field is a plain number, string, array or table, which TOML can always express.
        toml::to_string(&raw).expect("a scene file is always representable as TOML")
    }
}
