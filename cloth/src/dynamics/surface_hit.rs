use crate::geometry::Bvh;
use crate::math::{Real, Vec3};

use super::attractor::{AttractionLaw, Attractor, AttractorTarget};

/// Where a ray meets the simulated cloth: a triangle and barycentric weights, the two things
/// an [`Attractor`] needs, found without texture coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceHit {
    /// The hit triangle's particle indices, as in [`ClothGrid::triangles`](crate::model::ClothGrid::triangles).
    pub triangle: [u32; 3],
    /// Index of the triangle in that list.
    pub triangle_index: usize,
    /// Barycentric weights of the hit in `triangle`'s order: each ≥ 0, summing to 1.
    pub weights: [Real; 3],
    /// Distance from the ray's origin, m.
    pub distance: Real,
    /// The hit point, m.
    pub point: Vec3,
}

impl SurfaceHit {
    /// An attractor at the hit point pulling toward `target`, with the default softening.
    pub fn attractor(
        &self,
        target: AttractorTarget,
        law: AttractionLaw,
        stiffness: Real,
    ) -> Attractor {
        Attractor::new(self.triangle, self.weights, target, law, stiffness)
    }

    /// The nearest hit of each ray `(origin, direction)` on `triangles` at positions `x`.
    pub(crate) fn cast_all(
        triangles: &[[u32; 3]],
        x: &[Vec3],
        rays: &[(Vec3, Vec3)],
    ) -> Vec<Option<SurfaceHit>> {
        if rays.is_empty() {
            return Vec::new();
        }
        let bvh = Bvh::over_triangles(triangles, x);
        rays.iter()
            .map(|(origin, direction)| {
                let hit = bvh.ray_cast(triangles, x, origin, direction)?;
                let triangle = triangles[hit.triangle];
                let point = (0..3)
                    .map(|k| x[triangle[k] as usize] * hit.weights[k])
                    .sum();
                Some(SurfaceHit {
                    triangle,
                    triangle_index: hit.triangle,
                    weights: hit.weights,
                    distance: hit.distance,
                    point,
                })
            })
            .collect()
    }
}
