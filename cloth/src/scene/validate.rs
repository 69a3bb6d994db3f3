//! `SceneFile` → `Scene`: every check that types alone cannot make, and the way back.

use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

use crate::camera::{Camera, CameraError};
use crate::dynamics::{Attractor, SelfCollisionParams, SimParams, Substeps};
use crate::math::{Mat3, Real, Vec3};
use crate::model::{ClothGrid, FabricParam, Pose};
use crate::tracks::AttractorSettings;

use super::scene_file::{
    BoundsTable, CameraTable, ClothTable, DrivenTable, FitTable, InitialMode, PrintTable,
    SceneFile, SceneTable, SilhouettePullTable, SimulationTable, SubstepsValue, TrackingTable,
};
use super::{
    CameraUse, DrivenPoint, FreeParam, InitialPose, PrintSettings, Scene, SceneCamera, SceneError,
    SilhouettePull, TrackingSettings,
};

/// Substep cap for `substeps = "adaptive"` when `max_substeps` is omitted.
pub(crate) const DEFAULT_MAX_SUBSTEPS: u32 = 64;

impl SceneFile {
    /// Checks the parsed file and builds the typed scene; `file` names it in errors.
    pub(crate) fn validate(self, file: &Path) -> Result<Scene, SceneError> {
        let v = Validator { file };
        let SceneTable {
            name,
            fps,
            frames,
            gravity,
        } = self.scene;
        if name.is_empty() {
            return Err(v.invalid("scene.name", "\"\"", "must not be empty"));
        }
        if !(fps.is_finite() && fps > 0.0) {
            return Err(v.invalid("scene.fps", fps, "must be finite and > 0"));
        }
        if frames == 0 {
            return Err(v.invalid("scene.frames", frames, "must be >= 1"));
        }
        v.finite("scene.gravity", &gravity)?;

        let (grid, initial) = v.cloth(&self.cloth)?;

        let fabric = self.fabric;
        if let Err((param, reason)) = fabric.validate() {
            let value = fabric.get(param);
            return Err(SceneError::InvalidFabric {
                file: v.path(),
                param,
                value,
                reason,
            });
        }
        let free = v.bounds(self.fit.unwrap_or_default().bounds)?;
        let sim = SimParams {
            self_collision: v.self_collision(&self.cloth, &grid)?,
            ..v.simulation(self.simulation.unwrap_or_default())?
        };
        let driven = v.driven(&grid, self.driven)?;
        let cameras = v.cameras(&grid, &initial, self.cameras)?;
        let tracking = self.tracking.map(|t| v.tracking(t)).transpose()?;
        let silhouette_pull = self
            .silhouette_pull
            .map(|p| v.silhouette_pull(&p))
            .transpose()?;
        let print = self.print.map(|p| v.print(p)).transpose()?;

        Ok(Scene {
            name,
            fps,
            frames,
            gravity: Vec3::from(gravity),
            grid,
            initial,
            fabric,
            free,
            driven,
            cameras,
            sim,
            tracking,
            silhouette_pull,
            print,
        })
    }
}

struct Validator<'a> {
    file: &'a Path,
}

impl Validator<'_> {
    fn path(&self) -> PathBuf {
        self.file.to_path_buf()
    }

    fn invalid(
        &self,
        field: impl Into<String>,
        value: impl std::fmt::Debug,
        reason: &'static str,
    ) -> SceneError {
        SceneError::InvalidValue {
            file: self.path(),
            field: field.into(),
            value: format!("{value:?}"),
            reason,
        }
    }

    fn finite(&self, field: &str, values: &[Real]) -> Result<(), SceneError> {
        if values.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.invalid(field, values, "must be finite"))
        }
    }

    fn cloth(&self, c: &ClothTable) -> Result<(ClothGrid, InitialPose), SceneError> {
        let [nu, nv] = c.resolution;
        if nu < 2 || nv < 2 {
            return Err(self.invalid(
                "cloth.resolution",
                c.resolution,
                "needs >= 2 particles per axis",
            ));
        }
        let [width, height] = c.size;
        if !(width.is_finite() && height.is_finite() && width > 0.0 && height > 0.0) {
            return Err(self.invalid("cloth.size", c.size, "must be finite and > 0"));
        }
        let initial = match c.initial {
            Some(InitialMode::Estimate) => {
                for (field, present) in [
                    ("cloth.origin", c.origin.is_some()),
                    ("cloth.yaw_deg", c.yaw_deg.is_some()),
                ] {
                    if present {
                        return Err(SceneError::Conflict {
                            file: self.path(),
                            field: "cloth.initial".into(),
                            other: field.into(),
                        });
                    }
                }
                InitialPose::Estimate
            }
            None => {
                let default = Pose::default();
                let origin = c.origin.unwrap_or(default.origin);
                let yaw_deg = c.yaw_deg.unwrap_or(default.yaw_deg);
                self.finite("cloth.origin", &origin)?;
                if origin[1] != 0.0 {
                    return Err(self.invalid(
                        "cloth.origin",
                        origin,
                        "y must be 0 (the cloth starts on the ground)",
                    ));
                }
                if !yaw_deg.is_finite() {
                    return Err(self.invalid("cloth.yaw_deg", yaw_deg, "must be finite"));
                }
                InitialPose::Known(Pose { origin, yaw_deg })
            }
        };
        Ok((ClothGrid::new(nu, nv, width, height), initial))
    }

    /// `cloth.self_collision` and `cloth.thickness`. A thickness is checked even with
    /// self-collision off, so that switching it on later cannot reveal a bad value.
    fn self_collision(
        &self,
        c: &ClothTable,
        grid: &ClothGrid,
    ) -> Result<Option<SelfCollisionParams>, SceneError> {
        let thickness = c
            .thickness
            .unwrap_or(SelfCollisionParams::DEFAULT_THICKNESS);
        if !(thickness.is_finite() && thickness > 0.0) {
            return Err(self.invalid("cloth.thickness", thickness, "must be finite and > 0"));
        }
        // On the flat cloth a particle lies this far from the nearest triangle it is not
        // part of (across a cell's diagonal); a thicker cloth would repel itself at rest.
        let (du, dv) = grid.spacing();
        if thickness >= du * dv / libm::hypot(du, dv) {
            return Err(self.invalid(
                "cloth.thickness",
                thickness,
                "must be smaller than the flat cloth's distance from a particle to the nearest \
                 triangle it is not part of (cell width × height / cell diagonal)",
            ));
        }
        Ok(c.self_collision
            .unwrap_or(false)
            .then_some(SelfCollisionParams { thickness }))
    }

    /// `[tracking]`. The path must stay inside the scene directory so that the file can travel
    /// with the scene to workers.
    fn tracking(&self, t: TrackingTable) -> Result<TrackingSettings, SceneError> {
        self.inside_scene("tracking.tracks", &t.tracks)?;
        if !(t.stiffness.is_finite() && t.stiffness >= 0.0) {
            return Err(self.invalid("tracking.stiffness", t.stiffness, "must be finite and >= 0"));
        }
        let softening = t.softening.unwrap_or(Attractor::DEFAULT_SOFTENING);
        if !(softening.is_finite() && softening > 0.0) {
            return Err(self.invalid("tracking.softening", softening, "must be finite and > 0"));
        }
        let max_force = t.max_force.unwrap_or(AttractorSettings::DEFAULT_MAX_FORCE);
        if max_force.is_nan() || max_force <= 0.0 {
            return Err(self.invalid("tracking.max_force", max_force, "must be > 0 (inf: no cap)"));
        }
        let score = t.score.unwrap_or(0.0);
        if !(score.is_finite() && score >= 0.0) {
            return Err(self.invalid("tracking.score", score, "must be finite and >= 0"));
        }
        Ok(TrackingSettings {
            tracks: t.tracks,
            attractor: AttractorSettings {
                law: t.law.into(),
                stiffness: t.stiffness,
                softening,
                max_force,
            },
            score,
        })
    }

    /// `[print]`. The directory must stay inside the scene directory so that its masks can
    /// travel with the scene to workers.
    fn print(&self, p: PrintTable) -> Result<PrintSettings, SceneError> {
        self.inside_scene("print.masks", &p.masks)?;
        if !(p.weight.is_finite() && p.weight > 0.0) {
            return Err(self.invalid("print.weight", p.weight, "must be finite and > 0"));
        }
        Ok(PrintSettings {
            masks: p.masks,
            weight: p.weight,
        })
    }

    /// A path that names something inside the scene directory: relative, plain components.
    fn inside_scene(&self, field: &str, path: &Path) -> Result<(), SceneError> {
        let inside = path.components().all(|c| matches!(c, Component::Normal(_)));
        if path.as_os_str().is_empty() || !inside {
            return Err(self.invalid(
                field,
                path,
                "must be a relative path inside the scene directory",
            ));
        }
        Ok(())
    }

    /// `[silhouette_pull]`.
    fn silhouette_pull(&self, p: &SilhouettePullTable) -> Result<SilhouettePull, SceneError> {
        if !(p.rate.is_finite() && p.rate >= 0.0) {
            return Err(self.invalid("silhouette_pull.rate", p.rate, "must be finite and >= 0"));
        }
        let reach = p.reach.unwrap_or(SilhouettePull::DEFAULT_REACH);
        if reach == 0 {
            return Err(self.invalid("silhouette_pull.reach", reach, "must be >= 1"));
        }
        Ok(SilhouettePull {
            rate: p.rate,
            reach,
        })
    }

    fn bounds(&self, table: BTreeMap<String, BoundsTable>) -> Result<Vec<FreeParam>, SceneError> {
        let mut free = Vec::with_capacity(table.len());
        for (name, b) in &table {
            let Some(param) = FabricParam::from_name(name) else {
                return Err(SceneError::UnknownParameter {
                    file: self.path(),
                    name: name.clone(),
                });
            };
            let BoundsTable { min, max, log } = *b;
            let reason = if !(min.is_finite() && max.is_finite()) {
                Some("bounds must be finite")
            } else if min >= max {
                Some("min must be < max")
            } else if log && min <= 0.0 {
                Some("log-scaled bounds need min > 0")
            } else {
                None
            };
            if let Some(reason) = reason {
                return Err(SceneError::InvalidBounds {
                    file: self.path(),
                    param,
                    min,
                    max,
                    log,
                    reason,
                });
            }
            free.push(FreeParam {
                param,
                min,
                max,
                log,
            });
        }
        // Canonical order, not the file's (alphabetical from the map), so scenes compare equal.
        free.sort_by_key(|f| f.param);
        Ok(free)
    }

    fn simulation(&self, s: SimulationTable) -> Result<SimParams, SceneError> {
        let default = SimParams::default();
        let max = match s.max_substeps {
            None => DEFAULT_MAX_SUBSTEPS,
            Some(n) => self.count("simulation.max_substeps", n)?,
        };
        let substeps = match s.substeps {
            None => default.substeps,
            Some(SubstepsValue::Adaptive) => Substeps::Adaptive { max },
            Some(SubstepsValue::Count(n)) => Substeps::Fixed(self.count("simulation.substeps", n)?),
        };
        let cg_tolerance = s.cg_tolerance.unwrap_or(default.cg_tolerance);
        if !(cg_tolerance.is_finite() && cg_tolerance > 0.0) {
            return Err(self.invalid(
                "simulation.cg_tolerance",
                cg_tolerance,
                "must be finite and > 0",
            ));
        }
        let cg_max_iterations = match s.cg_max_iterations {
            None => default.cg_max_iterations,
            Some(n) => self.count("simulation.cg_max_iterations", n)?,
        };
        let max_strain = s.max_strain.unwrap_or(default.max_strain);
        if !(max_strain.is_finite() && max_strain > 0.0) {
            return Err(self.invalid(
                "simulation.max_strain",
                max_strain,
                "must be finite and > 0",
            ));
        }
        Ok(SimParams {
            substeps,
            cg_tolerance,
            cg_max_iterations,
            max_strain,
            ..default
        })
    }

    /// A count in 1..=u32::MAX.
    fn count(&self, field: &str, n: i64) -> Result<u32, SceneError> {
        match u32::try_from(n) {
            Ok(c) if c >= 1 => Ok(c),
            _ => Err(self.invalid(field, n, "must be an integer in 1..=4294967295")),
        }
    }

    fn driven(
        &self,
        grid: &ClothGrid,
        driven: Vec<DrivenTable>,
    ) -> Result<Vec<DrivenPoint>, SceneError> {
        let mut points: Vec<DrivenPoint> = Vec::with_capacity(driven.len());
        for (index, d) in driven.into_iter().enumerate() {
            let particle = (d.particle[0], d.particle[1]);
            if particle.0 >= grid.nu || particle.1 >= grid.nv {
                return Err(SceneError::DrivenOffGrid {
                    file: self.path(),
                    index,
                    particle,
                    nu: grid.nu,
                    nv: grid.nv,
                });
            }
            if let Some(first) = points.iter().position(|p| p.particle == particle) {
                return Err(SceneError::DuplicateDriven {
                    file: self.path(),
                    index,
                    first,
                    particle,
                });
            }
            points.push(DrivenPoint {
                particle,
                index: grid.index(particle.0, particle.1),
                trajectory: d.trajectory,
            });
        }
        Ok(points)
    }

    fn cameras(
        &self,
        grid: &ClothGrid,
        initial: &InitialPose,
        tables: Vec<CameraTable>,
    ) -> Result<Vec<SceneCamera>, SceneError> {
        if tables.is_empty() {
            return Err(SceneError::NoCameras { file: self.path() });
        }
        let corners = match initial {
            InitialPose::Known(pose) => {
                let p = grid.flat_positions(pose);
                let (i1, j1) = (grid.nu - 1, grid.nv - 1);
                [(0, 0), (i1, 0), (0, j1), (i1, j1)]
                    .map(|(i, j)| ((i, j), p[grid.index(i, j)]))
                    .to_vec()
            }
            // The pose is unknown until estimated, so there is nothing to check yet.
            InitialPose::Estimate => Vec::new(),
        };
        let mut cameras: Vec<SceneCamera> = Vec::with_capacity(tables.len());
        for (index, c) in tables.into_iter().enumerate() {
            let camera = self.camera(index, &c)?;
            if let Some(first) = cameras.iter().position(|o| o.name == c.name) {
                return Err(SceneError::DuplicateCamera {
                    file: self.path(),
                    index,
                    first,
                    name: c.name,
                });
            }
            for &(corner, world) in &corners {
                let z_cam = camera.to_camera(&world).z;
                if z_cam <= 0.0 {
                    return Err(SceneError::ClothBehindCamera {
                        file: self.path(),
                        index,
                        name: c.name,
                        corner,
                        z_cam,
                    });
                }
            }
            cameras.push(SceneCamera {
                name: c.name,
                camera,
                usage: c.usage,
            });
        }
        if !cameras.iter().any(|c| c.usage == CameraUse::Fit) {
            return Err(SceneError::NoFitCamera { file: self.path() });
        }
        Ok(cameras)
    }

    fn camera(&self, index: usize, c: &CameraTable) -> Result<Camera, SceneError> {
        let field = |name: &str| format!("camera[{index}].{name}");
        if !valid_camera_name(&c.name) {
            return Err(self.invalid(
                field("name"),
                &c.name,
                "must be a non-empty directory name of letters, digits, '_', '-' and '.'",
            ));
        }
        if let Some(calib) = &c.calib {
            return Err(SceneError::CalibNotSupported {
                file: self.path(),
                index,
                name: c.name.clone(),
                calib: calib.clone(),
            });
        }
        let missing = |name: &str| SceneError::MissingField {
            file: self.path(),
            field: field(name),
        };
        let k = c.k.ok_or_else(|| missing("K"))?;
        let r = c.r.ok_or_else(|| missing("R"))?;
        let t = c.t.ok_or_else(|| missing("t"))?;
        let dist = c.dist.unwrap_or([0.0; 5]);
        let [width, height] = c.image_size;
        Camera::new(
            rows_to_mat(&k),
            dist,
            rows_to_mat(&r),
            Vec3::from(t),
            width,
            height,
        )
        .map_err(|source| {
            let name = match &source {
                CameraError::NonFinite { field } => field,
                CameraError::SingularK => "K",
                CameraError::NotRotation { .. } => "R",
                CameraError::ImageSize { .. } => "image_size",
                // Only `Camera::look_at` builds this, never a scene file; name the pose.
                _ => "R",
            };
            let field = field(name);
            SceneError::InvalidCamera {
                file: self.path(),
                field,
                name: c.name.clone(),
                source,
            }
        })
    }
}

/// Camera names become directory names, so keep them portable and free of path separators.
fn valid_camera_name(name: &str) -> bool {
    !name.is_empty()
        && name != "."
        && name != ".."
        && name
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || matches!(ch, '_' | '-' | '.'))
}

fn rows_to_mat(rows: &[[Real; 3]; 3]) -> Mat3 {
    Mat3::from_fn(|r, c| rows[r][c])
}

fn mat_to_rows(m: &Mat3) -> [[Real; 3]; 3] {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

impl From<&Scene> for SceneFile {
    fn from(s: &Scene) -> SceneFile {
        let (origin, yaw_deg, initial) = match s.initial {
            InitialPose::Known(pose) => (Some(pose.origin), Some(pose.yaw_deg), None),
            InitialPose::Estimate => (None, None, Some(InitialMode::Estimate)),
        };
        let bounds: BTreeMap<String, BoundsTable> = s
            .free
            .iter()
            .map(|f| {
                (
                    f.param.name().to_string(),
                    BoundsTable {
                        min: f.min,
                        max: f.max,
                        log: f.log,
                    },
                )
            })
            .collect();
        let (substeps, max_substeps) = match s.sim.substeps {
            Substeps::Fixed(n) => (SubstepsValue::Count(n.into()), None),
            Substeps::Adaptive { max } => (SubstepsValue::Adaptive, Some(max.into())),
        };
        SceneFile {
            scene: SceneTable {
                name: s.name.clone(),
                fps: s.fps,
                frames: s.frames,
                gravity: s.gravity.into(),
            },
            cloth: ClothTable {
                size: [s.grid.width, s.grid.height],
                resolution: [s.grid.nu, s.grid.nv],
                origin,
                yaw_deg,
                initial,
                self_collision: s.sim.self_collision.map(|_| true),
                thickness: s.sim.self_collision.map(|p| p.thickness),
            },
            fabric: s.fabric,
            fit: (!bounds.is_empty()).then_some(FitTable { bounds }),
            simulation: Some(SimulationTable {
                substeps: Some(substeps),
                max_substeps,
                cg_tolerance: Some(s.sim.cg_tolerance),
                cg_max_iterations: Some(s.sim.cg_max_iterations.into()),
                max_strain: Some(s.sim.max_strain),
            }),
            driven: s
                .driven
                .iter()
                .map(|d| DrivenTable {
                    particle: [d.particle.0, d.particle.1],
                    trajectory: d.trajectory.clone(),
                })
                .collect(),
            cameras: s
                .cameras
                .iter()
                .map(|c| CameraTable {
                    name: c.name.clone(),
                    image_size: [c.camera.width(), c.camera.height()],
                    k: Some(mat_to_rows(c.camera.k())),
                    dist: Some(*c.camera.dist()),
                    r: Some(mat_to_rows(c.camera.r())),
                    t: Some((*c.camera.t()).into()),
                    calib: None,
                    usage: c.usage,
                })
                .collect(),
            tracking: s.tracking.as_ref().map(|t| TrackingTable {
                tracks: t.tracks.clone(),
                law: t.attractor.law.into(),
                stiffness: t.attractor.stiffness,
                softening: Some(t.attractor.softening),
                max_force: Some(t.attractor.max_force),
                score: (t.score > 0.0).then_some(t.score),
            }),
            silhouette_pull: s.silhouette_pull.map(|p| SilhouettePullTable {
                rate: p.rate,
                reach: Some(p.reach),
            }),
            print: s.print.as_ref().map(|p| PrintTable {
                masks: p.masks.clone(),
                weight: p.weight,
            }),
        }
    }
}
