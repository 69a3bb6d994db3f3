//! The attractors of a scene's silhouette pull (see [`SilhouettePull`]).

use crate::camera::Camera;
use crate::dynamics::{AttractionLaw, Attractor, AttractorTarget};
use crate::math::{Point2, Real, Vec3};
use crate::raster::BitMask;
use crate::scene::SilhouettePull;

/// How much further, px, a particle's image may be from the observed silhouette than from the
/// rendered one and still count as on it.
const DEAD_ZONE: Real = 1.0;

/// For each particle, a mesh triangle it belongs to with weights that put the surface point on
/// the particle (an attractor acts on surface points); `None` for a particle of no triangle.
pub(crate) type ParticleTriangle = Option<([u32; 3], [Real; 3])>;

/// [`ParticleTriangle`] of every particle of a mesh of `particles` with `triangles`.
pub(crate) fn particle_triangles(
    particles: usize,
    triangles: &[[u32; 3]],
) -> Vec<ParticleTriangle> {
    let mut of = vec![None; particles];
    for t in triangles {
        for (slot, &p) in t.iter().enumerate() {
            let mut weights = [0.0; 3];
            weights[slot] = 1.0;
            of[p as usize].get_or_insert((*t, weights));
        }
    }
    of
}

/// A particle a camera sees more than [`DEAD_ZONE`] off the observed silhouette.
pub(crate) struct Stray {
    particle: usize,
    image: Point2,
    /// The centre of the nearest observed pixel.
    nearest: Point2,
}

/// The particles at `positions` that `camera` sees more than a pixel off `observed`, within the
/// pull's reach. Only for these is the cloth's own silhouette needed.
pub(crate) fn strays(
    pull: &SilhouettePull,
    camera: &Camera,
    observed: &BitMask,
    positions: &[Vec3],
) -> Vec<Stray> {
    positions
        .iter()
        .enumerate()
        .filter_map(|(particle, p)| {
            let image = camera.project(p)?;
            let nearest = nearest_set_pixel(observed, image, pull.reach)?;
            ((nearest - image).norm() > DEAD_ZONE).then_some(Stray {
                particle,
                image,
                nearest,
            })
        })
        .collect()
}

/// Appends to `out` one attractor for each of the `strays` that `camera` sees further from the
/// observed silhouette than from `simulated` (the same cloth rendered: a particle that strayed
/// off the silhouette, not one on a sliver too thin to cover a pixel) by more than a pixel:
/// toward the ray through the nearest observed pixel's centre, with stiffness `mass × rate`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn pull_attractors(
    pull: &SilhouettePull,
    camera: &Camera,
    simulated: &BitMask,
    strays: &[Stray],
    positions: &[Vec3],
    masses: &[Real],
    triangles: &[ParticleTriangle],
    out: &mut Vec<Attractor>,
) {
    let centre = camera.centre();
    let far = Real::from(pull.reach);
    for stray in strays {
        let Some((triangle, weights)) = triangles[stray.particle] else {
            continue;
        };
        let (image, shift) = (stray.image, stray.nearest - stray.image);
        let rendered =
            nearest_set_pixel(simulated, image, pull.reach).map_or(far, |q| (q - image).norm());
        if shift.norm() - rendered <= DEAD_ZONE {
            continue;
        }
        let Some(through) = lift(camera, &positions[stray.particle], shift) else {
            continue;
        };
        out.push(Attractor::new(
            triangle,
            weights,
            AttractorTarget::ray_through(through, through - centre),
            AttractionLaw::Linear,
            masses[stray.particle] * pull.rate,
        ));
    }
}

/// The centre of the set pixel of `mask` nearest `image` (`image` itself when its pixel is
/// set), searched out to `reach` pixels.
fn nearest_set_pixel(mask: &BitMask, image: Point2, reach: u32) -> Option<Point2> {
    let (w, h) = (i64::from(mask.width()), i64::from(mask.height()));
    let (x0, y0) = (image.x.floor() as i64, image.y.floor() as i64);
    let set =
        |x: i64, y: i64| (0..w).contains(&x) && (0..h).contains(&y) && mask.get(x as u32, y as u32);
    if set(x0, y0) {
        return Some(image);
    }
    let reach = i64::from(reach);
    // Nothing of the mask within reach of a pixel this far outside the image.
    if x0 < -reach || y0 < -reach || x0 >= w + reach || y0 >= h + reach {
        return None;
    }
    let mut best: Option<(i64, i64, i64)> = None;
    for r in 1..=reach {
        // Every pixel of ring r is at least r away: stop once the best is nearer.
        if best.is_some_and(|(d2, _, _)| d2 <= r * r) {
            break;
        }
        let mut consider = |x: i64, y: i64| {
            if set(x, y) {
                let d2 = (x - x0).pow(2) + (y - y0).pow(2);
                if best.is_none_or(|(b, _, _)| d2 < b) {
                    best = Some((d2, x, y));
                }
            }
        };
        for d in -r..=r {
            consider(x0 + d, y0 - r);
            consider(x0 + d, y0 + r);
        }
        for d in -r + 1..r {
            consider(x0 - r, y0 + d);
            consider(x0 + r, y0 + d);
        }
    }
    best.filter(|&(d2, _, _)| d2 <= reach * reach)
        .map(|(_, x, y)| Point2::new(x as Real + 0.5, y as Real + 0.5))
}

/// A point near `p` whose image is `p`'s moved by `shift` pixels: the least 3-D move that
/// does so to first order (`Jᵀ (J Jᵀ)⁻¹ shift` with `J` the projection's Jacobian), which is
/// across the camera's line of sight.
fn lift(camera: &Camera, p: &Vec3, shift: nalgebra::Vector2<Real>) -> Option<Vec3> {
    const H: Real = 1e-6;
    let at = camera.project(p)?;
    let mut j = nalgebra::Matrix2x3::<Real>::zeros();
    for axis in 0..3 {
        let mut q = *p;
        q[axis] += H;
        let d = (camera.project(&q)? - at) / H;
        j[(0, axis)] = d.x;
        j[(1, axis)] = d.y;
    }
    let jjt = j * j.transpose();
    let solved = jjt.try_inverse()? * shift;
    let moved = p + j.transpose() * solved;
    moved.iter().all(|c| c.is_finite()).then_some(moved)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Mat3;

    fn camera() -> Camera {
        let k = Mat3::new(500.0, 0.0, 32.0, 0.0, 500.0, 24.0, 0.0, 0.0, 1.0);
        Camera::look_at(
            k,
            [0.0; 5],
            &Vec3::new(0.0, 0.0, 2.0),
            &Vec3::zeros(),
            &Vec3::y(),
            64,
            48,
        )
        .expect("valid camera")
    }

    #[test]
    fn the_nearest_set_pixel_is_found_within_reach_only() {
        let mask = BitMask::from_fn(64, 48, |x, y| x >= 40 && y < 10);
        let at = |x: f64, y: f64| nearest_set_pixel(&mask, Point2::new(x, y), 8);
        assert_eq!(at(45.2, 3.7), Some(Point2::new(45.2, 3.7)));
        assert_eq!(at(35.5, 5.5), Some(Point2::new(40.5, 5.5)));
        assert_eq!(at(38.5, 12.5), Some(Point2::new(40.5, 9.5)));
        assert_eq!(at(20.5, 5.5), None);
        assert_eq!(at(70.5, 5.5), Some(Point2::new(63.5, 5.5)));
        assert_eq!(at(-30.0, 5.5), None);
    }

    #[test]
    fn a_lifted_point_projects_where_it_was_moved() {
        let cam = camera();
        let p = Vec3::new(0.01, 0.02, 0.1);
        let shift = nalgebra::Vector2::new(3.0, -2.0);
        let moved = lift(&cam, &p, shift).expect("invertible");
        let image = cam.project(&moved).expect("in front");
        let expected = cam.project(&p).expect("in front") + shift;
        assert!(
            (image - expected).norm() < 0.01,
            "{image} against {expected}"
        );
        // Across the line of sight: no nearer to the camera or further from it.
        let sight = (p - cam.centre()).normalize();
        assert!((moved - p).dot(&sight).abs() < 1e-3 * (moved - p).norm());
    }

    #[test]
    fn particles_off_the_silhouette_are_pulled_and_those_on_it_are_not() {
        let cam = camera();
        let mask = BitMask::from_fn(64, 48, |x, _| x < 32);
        // Left of the image centre is on the silhouette, right of it off; the last particle
        // is a quarter of a pixel past the outline, which counts as on it. The cloth was
        // rendered a pixel wide around each particle.
        let positions = [
            Vec3::new(-0.01, 0.0, 0.0),
            Vec3::new(0.01, 0.0, 0.0),
            Vec3::new(0.01, 0.01, 0.0),
            Vec3::new(0.001, 0.0, 0.0),
        ];
        let triangles = particle_triangles(4, &[[0, 1, 2], [1, 2, 3]]);
        let pull = SilhouettePull {
            rate: 10.0,
            reach: 32,
        };
        let mut out = Vec::new();
        let images: Vec<Point2> = positions.iter().map(|p| cam.project(p).unwrap()).collect();
        let rendered = BitMask::from_fn(64, 48, |x, y| {
            let centre = Point2::new(Real::from(x) + 0.5, Real::from(y) + 0.5);
            images.iter().any(|q| (q - centre).norm() < 1.0)
        });
        let strays = strays(&pull, &cam, &mask, &positions);
        pull_attractors(
            &pull, &cam, &rendered, &strays, &positions, &[0.5; 4], &triangles, &mut out,
        );
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].triangle, triangles[1].unwrap().0);
        for a in &out {
            assert_eq!(a.stiffness, 5.0);
            let force = a.force(&positions);
            assert!(force.x < 0.0, "{force}");
        }
    }
}
