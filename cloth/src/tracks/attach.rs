use crate::dynamics::{AttractionLaw, Attractor, AttractorTarget, Simulator};
use crate::math::{Real, Vec3};
use crate::model::{ClothGrid, Pose};

use super::{Anchor, Observation, Target};

/// How observations pull on the cloth: one law, stiffness, softening and force cap for all of
/// them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttractorSettings {
    pub law: AttractionLaw,
    /// `k` of the law (see [`AttractionLaw`]), ≥ 0.
    pub stiffness: Real,
    /// `ε` of the reciprocal laws, m, > 0.
    pub softening: Real,
    /// Largest pull of one attractor, N, > 0 (`INFINITY`: none).
    pub max_force: Real,
}

impl AttractorSettings {
    /// Force cap unless set otherwise, N: half the weight of a 1 m² light cotton (0.2 kg/m²),
    /// twice the reciprocal law's peak at k = 0.01 N·m and ε = 1 cm. Forty such pulls at
    /// cross purposes crumple the default fabric but do not tear it (`tests/attractors.rs`).
    pub const DEFAULT_MAX_FORCE: Real = 1.0;

    /// A linear law with stiffness `stiffness`, N/m.
    pub fn linear(stiffness: Real) -> AttractorSettings {
        AttractorSettings {
            law: AttractionLaw::Linear,
            stiffness,
            softening: Attractor::DEFAULT_SOFTENING,
            max_force: AttractorSettings::DEFAULT_MAX_FORCE,
        }
    }
}

/// The attractors for one frame's `observations`, for the cloth of `sim` (a `grid` that lay
/// flat in `pose` at frame 0) in the state the frame starts from.
///
/// A rest anchor is mapped to (u, v) through `pose`; a previous-ray anchor is cast against the
/// cloth as it is now. Observations whose anchor falls off the cloth, or whose ray misses it,
/// pull on nothing and are skipped.
pub fn frame_attractors(
    sim: &Simulator,
    grid: &ClothGrid,
    pose: &Pose,
    observations: &[Observation],
    settings: &AttractorSettings,
) -> Vec<Attractor> {
    if observations.is_empty() {
        return Vec::new();
    }
    let rays: Vec<(Vec3, Vec3)> = observations
        .iter()
        .filter_map(|o| match o.anchor {
            Anchor::PreviousRay { origin, direction } => {
                Some((Vec3::from(origin), Vec3::from(direction)))
            }
            Anchor::Rest { .. } => None,
        })
        .collect();
    let mut hits = sim.cast_rays(&rays).into_iter();
    let origin = Vec3::from(pose.origin);
    let (u_axis, v_axis) = (pose.u_axis(), pose.v_axis());
    observations
        .iter()
        .filter_map(|o| {
            let (triangle, weights) = match o.anchor {
                Anchor::Rest { x, z } => {
                    let p = Vec3::new(x, 0.0, z) - origin;
                    grid.locate(p.dot(&u_axis), p.dot(&v_axis))?
                }
                Anchor::PreviousRay { .. } => {
                    let hit = hits.next().flatten()?;
                    (hit.triangle, hit.weights)
                }
            };
            let target = match o.target {
                Target::Point { position } => AttractorTarget::Point(Vec3::from(position)),
                Target::Ray { origin, direction } => {
                    AttractorTarget::ray_through(Vec3::from(origin), Vec3::from(direction))
                }
            };
            Some(
                Attractor::new(triangle, weights, target, settings.law, settings.stiffness)
                    .with_softening(settings.softening)
                    .with_max_force(settings.max_force),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{ClothState, SimParams};
    use crate::model::Fabric;

    #[test]
    fn anchors_land_on_the_surface_points_they_name() {
        let grid = ClothGrid::new(6, 6, 1.0, 1.0);
        let pose = Pose {
            origin: [0.5, 0.0, 0.2],
            yaw_deg: 20.0,
        };
        let mut sim = Simulator::new(
            &grid,
            &Fabric::default(),
            &SimParams::default(),
            Vec3::new(0.0, -9.81, 0.0),
            &[],
        );
        let flat = grid.flat_positions(&pose);
        sim.set_state(&ClothState::at_rest(flat.clone()));
        let on_cloth = Vec3::from(pose.origin) + pose.u_axis() * 0.37 + pose.v_axis() * 0.81;
        let marker = [0.1, 0.5, 0.2];
        let observations = [
            Observation {
                feature: None,
                anchor: Anchor::Rest {
                    x: on_cloth.x,
                    z: on_cloth.z,
                },
                target: Target::Point { position: marker },
            },
            // Off the cloth: skipped.
            Observation {
                feature: None,
                anchor: Anchor::Rest { x: -3.0, z: 0.0 },
                target: Target::Point { position: marker },
            },
            Observation {
                feature: None,
                anchor: Anchor::PreviousRay {
                    origin: [on_cloth.x, 2.0, on_cloth.z],
                    direction: [0.0, -1.0, 0.0],
                },
                target: Target::Ray {
                    origin: [0.0, 1.0, 0.0],
                    direction: [1.0, 0.0, 0.0],
                },
            },
            // A ray that misses the cloth: skipped.
            Observation {
                feature: None,
                anchor: Anchor::PreviousRay {
                    origin: [on_cloth.x, 2.0, on_cloth.z],
                    direction: [0.0, 1.0, 0.0],
                },
                target: Target::Point { position: marker },
            },
        ];
        let settings = AttractorSettings::linear(5.0);
        let attractors = frame_attractors(&sim, &grid, &pose, &observations, &settings);
        assert_eq!(attractors.len(), 2);
        for a in &attractors {
            assert!((a.surface_point(&flat) - on_cloth).norm() < 1e-9);
            assert_eq!((a.law, a.stiffness), (AttractionLaw::Linear, 5.0));
        }
        assert_eq!(
            attractors[0].target,
            AttractorTarget::Point(Vec3::from(marker))
        );
        // The ray target pulls straight up toward the line y = 1, z = 0 ... across it only.
        let f = attractors[1].force(&flat);
        assert!(f.x.abs() < 1e-12 && f.y > 0.0 && f.z < 0.0, "{f}");
    }
}
