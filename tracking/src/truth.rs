//! How far tracks are from the truth of a synthetic scene (`truth/mesh/*.obj`).

use std::path::Path;

use clothfit_cloth::camera::Camera;
use clothfit_cloth::geometry::Bvh;
use clothfit_cloth::io::read_obj;
use clothfit_cloth::math::{Real, Vec3};
use clothfit_cloth::tracks::{Anchor, Target};

use crate::error::TrackingError;
use crate::track::TrackRun;

/// The true cloth surface in every frame: one triangle list, per-frame positions.
pub struct TruthMeshes {
    triangles: Vec<[u32; 3]>,
    frames: Vec<Vec<Vec3>>,
    trees: Vec<Bvh>,
}

impl TruthMeshes {
    /// Reads `dir/truth/mesh/<frame:06>.obj` for frames `0..frames`; `None` when the scene has
    /// no true meshes.
    pub fn read(dir: &Path, frames: u32) -> Result<Option<TruthMeshes>, TrackingError> {
        let mesh = |f: u32| dir.join("truth/mesh").join(format!("{f:06}.obj"));
        if !mesh(0).is_file() {
            return Ok(None);
        }
        let mut triangles = Vec::new();
        let mut positions = Vec::with_capacity(frames as usize);
        for f in 0..frames {
            let (x, t) = read_obj(&mesh(f))?;
            triangles = t;
            positions.push(x);
        }
        let trees = positions
            .iter()
            .map(|x| Bvh::over_triangles(&triangles, x))
            .collect();
        Ok(Some(TruthMeshes {
            triangles,
            frames: positions,
            trees,
        }))
    }

    /// The surface point a ray meets first at `frame`: (triangle, weights).
    fn cast(&self, frame: usize, origin: &Vec3, direction: &Vec3) -> Option<(usize, [Real; 3])> {
        let x = self.frames.get(frame)?;
        self.trees[frame]
            .ray_cast(&self.triangles, x, origin, direction)
            .map(|hit| (hit.triangle, hit.weights))
    }

    /// The material point that lay at ground point (x, z) at frame 0.
    fn rest(&self, x: Real, z: Real) -> Option<(usize, [Real; 3])> {
        self.cast(0, &Vec3::new(x, 1.0, z), &Vec3::new(0.0, -1.0, 0.0))
    }

    fn point(&self, frame: usize, (triangle, w): (usize, [Real; 3])) -> Option<Vec3> {
        let x = self.frames.get(frame)?;
        let t = self.triangles[triangle];
        Some((0..3).map(|k| x[t[k] as usize] * w[k]).sum())
    }
}

/// A 2-D observation farther than this from the truth is a mismatch, px.
pub const OUTLIER_PX: Real = 5.0;
/// A marker farther than this from the truth is a mismatch, mm.
pub const OUTLIER_MM: Real = 20.0;

fn median(v: &mut [Real]) -> Option<Real> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(Real::total_cmp);
    Some(v[v.len() / 2])
}

/// One frame's tracking quality.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameQuality {
    /// Observations made.
    pub observations: usize,
    /// Median image distance of 2-D observations from the true point's projection, px.
    pub reprojection_px: Option<Real>,
    /// Median distance of 3-D markers from the true point, mm.
    pub marker_mm: Option<Real>,
    /// Share of the scored observations off by more than [`OUTLIER_PX`] or [`OUTLIER_MM`]:
    /// mismatches, which a median hides.
    pub outliers: Option<Real>,
}

/// Per frame, how many features `run` tracked and, with `truth`, how far they are from it.
/// `cameras` are the footage's cameras, which `run`'s sightings index.
pub fn frame_quality(
    run: &TrackRun,
    cameras: &[Camera],
    truth: Option<&TruthMeshes>,
) -> Vec<FrameQuality> {
    run.tracks
        .frames
        .iter()
        .zip(&run.seen)
        .enumerate()
        .map(|(f, (observations, seen))| {
            let mut px = Vec::new();
            let mut mm = Vec::new();
            for (o, s) in observations.iter().zip(seen) {
                let Some(truth) = truth else { break };
                let material = match o.anchor {
                    Anchor::Rest { x, z } => truth.rest(x, z),
                    Anchor::PreviousRay { origin, direction } => f
                        .checked_sub(1)
                        .and_then(|p| truth.cast(p, &origin.into(), &direction.into())),
                };
                let Some(true_point) = material.and_then(|m| truth.point(f, m)) else {
                    continue;
                };
                match (o.target, s.camera) {
                    (Target::Point { position }, _) => {
                        mm.push((Vec3::from(position) - true_point).norm() * 1000.0)
                    }
                    (Target::Ray { .. }, Some(c)) => {
                        if let Some(q) = cameras[c].project(&true_point) {
                            let (dx, dy) =
                                (q.x - Real::from(s.pixel[0]), q.y - Real::from(s.pixel[1]));
                            px.push((dx * dx + dy * dy).sqrt());
                        }
                    }
                    (Target::Ray { .. }, None) => {}
                }
            }
            let scored = px.len() + mm.len();
            let outliers = px.iter().filter(|&&e| e > OUTLIER_PX).count()
                + mm.iter().filter(|&&e| e > OUTLIER_MM).count();
            FrameQuality {
                observations: observations.len(),
                reprojection_px: median(&mut px),
                marker_mm: median(&mut mm),
                outliers: (scored > 0).then(|| outliers as Real / scored as Real),
            }
        })
        .collect()
}
