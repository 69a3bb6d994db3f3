//! Camera rays through image points, and the geometry built on them: where a ray meets the
//! ground, and 3-D markers from rays of several cameras.

use clothfit_cloth::camera::Camera;
use clothfit_cloth::math::{Real, Vec3};
use opencv::core::{Mat, Point2d, Vector};

use crate::error::{CvContext, TrackingError};

/// A half-line from a camera centre through an image point; `direction` is unit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub direction: Vec3,
}

impl Ray {
    /// Where the ray meets the ground plane y = 0, if it goes down to it.
    pub fn ground_point(&self) -> Option<Vec3> {
        if self.direction.y >= -1e-9 || self.origin.y <= 0.0 {
            return None;
        }
        let s = -self.origin.y / self.direction.y;
        Some(self.origin + self.direction * s)
    }

    /// Distance from `p` to the ray's line, m.
    pub fn distance_to(&self, p: &Vec3) -> Real {
        let r = p - self.origin;
        (r - self.direction * self.direction.dot(&r)).norm()
    }
}

/// The rays of `camera` through `pixels` (pixel coordinates, centres at half-integers as in
/// OpenCV), undistorted with `cv::undistortPoints`.
pub fn pixel_rays(camera: &Camera, pixels: &[[f32; 2]]) -> Result<Vec<Ray>, TrackingError> {
    if pixels.is_empty() {
        return Ok(Vec::new());
    }
    let ctx = || "undistorting image points".to_string();
    let src: Vector<Point2d> = pixels
        .iter()
        .map(|p| Point2d::new(f64::from(p[0]), f64::from(p[1])))
        .collect();
    let k = camera.k();
    let k_mat = Mat::from_slice_2d(&[
        [k[(0, 0)], k[(0, 1)], k[(0, 2)]],
        [k[(1, 0)], k[(1, 1)], k[(1, 2)]],
        [k[(2, 0)], k[(2, 1)], k[(2, 2)]],
    ])
    .context(ctx)?;
    let dist = Mat::from_slice(camera.dist()).context(ctx)?;
    let mut normalised: Vector<Point2d> = Vector::new();
    opencv::calib3d::undistort_points(
        &src,
        &mut normalised,
        &k_mat,
        &dist,
        &opencv::core::no_array(),
        &opencv::core::no_array(),
    )
    .context(ctx)?;
    let to_world = camera.r().transpose();
    let origin = camera.centre();
    Ok(normalised
        .iter()
        .map(|n| Ray {
            origin,
            direction: (to_world * Vec3::new(n.x, n.y, 1.0)).normalize(),
        })
        .collect())
}

/// The midpoint of the closest points of two rays' lines, or `None` when they are nearly
/// parallel (no stable intersection).
pub fn closest_midpoint(a: &Ray, b: &Ray) -> Option<Vec3> {
    let w = a.origin - b.origin;
    let (ab, aw, bw) = (
        a.direction.dot(&b.direction),
        a.direction.dot(&w),
        b.direction.dot(&w),
    );
    let denom = 1.0 - ab * ab;
    // Below ~2.5° between the rays, depth along them is ill-conditioned.
    if denom < 2e-3 {
        return None;
    }
    let s = (ab * bw - aw) / denom;
    let t = (bw - ab * aw) / denom;
    Some((a.origin + a.direction * s + b.origin + b.direction * t) * 0.5)
}

/// A 3-D marker from rays of several cameras: the mean over camera pairs of the midpoints of
/// their closest points, or `None` with fewer than two usable pairs' worth of agreement — when
/// any pair's midpoint lies farther than `max_spread` (m) from the mean, or any ray passes
/// farther than `max_spread` from it, the rays disagree (a mismatch) and are rejected.
pub fn triangulate(rays: &[Ray], max_spread: Real) -> Option<Vec3> {
    let mut mids = Vec::new();
    for (i, a) in rays.iter().enumerate() {
        for b in &rays[i + 1..] {
            mids.extend(closest_midpoint(a, b));
        }
    }
    if mids.is_empty() {
        return None;
    }
    let mean = mids.iter().sum::<Vec3>() / mids.len() as Real;
    let agree = mids.iter().all(|m| (m - mean).norm() <= max_spread)
        && rays.iter().all(|r| r.distance_to(&mean) <= max_spread);
    agree.then_some(mean)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clothfit_cloth::math::Mat3;

    fn camera(eye: Vec3, dist: [Real; 5]) -> Camera {
        let k = Mat3::new(500.0, 0.0, 320.0, 0.0, 480.0, 240.0, 0.0, 0.0, 1.0);
        Camera::look_at(
            k,
            dist,
            &eye,
            &Vec3::new(0.5, 0.0, 0.5),
            &Vec3::y(),
            640,
            480,
        )
        .expect("a valid camera")
    }

    #[test]
    fn rays_through_projections_pass_through_the_points() {
        let cam = camera(Vec3::new(2.0, 2.0, 3.0), [-0.2, 0.05, 0.001, -0.002, 0.01]);
        let points = [
            Vec3::new(0.5, 0.0, 0.5),
            Vec3::new(0.1, 0.3, 0.9),
            Vec3::new(0.9, 0.2, 0.0),
        ];
        let pixels: Vec<[f32; 2]> = points
            .iter()
            .map(|p| {
                let q = cam.project(p).expect("in front");
                [q.x as f32, q.y as f32]
            })
            .collect();
        let rays = pixel_rays(&cam, &pixels).unwrap();
        for (ray, p) in rays.iter().zip(&points) {
            // f32 pixels carry ~1e-4 px of rounding: a few µm at 3 m.
            assert!(ray.distance_to(p) < 2e-5, "{} m", ray.distance_to(p));
        }
        let g = rays[0].ground_point().expect("looks down");
        assert!((g - points[0]).norm() < 2e-5);
    }

    #[test]
    fn markers_triangulate_where_rays_meet_and_mismatches_are_rejected() {
        let target = Vec3::new(0.4, 0.25, 0.6);
        let eyes = [
            Vec3::new(2.0, 2.0, 3.0),
            Vec3::new(-1.5, 1.8, 2.5),
            Vec3::new(0.5, 2.5, -2.0),
        ];
        let rays: Vec<Ray> = eyes
            .iter()
            .map(|e| Ray {
                origin: *e,
                direction: (target - e).normalize(),
            })
            .collect();
        let marker = triangulate(&rays, 0.01).expect("consistent rays");
        assert!((marker - target).norm() < 1e-12);
        let mut wrong = rays.clone();
        wrong[2].direction = (target + Vec3::new(0.1, 0.0, 0.0) - eyes[2]).normalize();
        assert_eq!(triangulate(&wrong, 0.01), None);
        assert!(
            triangulate(&wrong, 0.2).is_some(),
            "tolerated with a loose spread"
        );
        // Parallel rays have no intersection.
        let parallel = [
            rays[0],
            Ray {
                origin: rays[0].origin + Vec3::x() * 0.1,
                ..rays[0]
            },
        ];
        assert_eq!(triangulate(&parallel, 1.0), None);
    }
}
