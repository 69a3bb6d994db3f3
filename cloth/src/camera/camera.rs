use crate::math::{Mat3, Point2, Real, Vec3};

/// Why camera parameters were rejected.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CameraError {
    #[error("{field} has a non-finite entry")]
    NonFinite { field: &'static str },
    #[error("K is singular or malformed (fx, fy must be non-zero, last row [0 0 1])")]
    SingularK,
    #[error("R is not a rotation (|RᵀR − I| = {orthogonality_error:.3e}, det = {det:.6})")]
    NotRotation {
        orthogonality_error: Real,
        det: Real,
    },
    #[error("image size {width}×{height} must be at least 1×1")]
    ImageSize { width: u32, height: u32 },
    #[error("look-at needs distinct eye and target and an up vector not along the view direction")]
    DegenerateLookAt,
}

/// An OpenCV pinhole camera: `x_cam = R·x_world + t`, then the `k1 k2 p1 p2 k3` distortion, then
/// `K`. Image coordinates in pixels, x right, y down, pixel centres at half-integers.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    k: Mat3,
    dist: [Real; 5],
    r: Mat3,
    t: Vec3,
    width: u32,
    height: u32,
}

impl Camera {
    /// Tolerance on `|RᵀR − I|` (max entry) for `R` to count as a rotation.
    pub const ROTATION_TOLERANCE: Real = 1e-6;

    /// Validates and builds a camera.
    pub fn new(
        k: Mat3,
        dist: [Real; 5],
        r: Mat3,
        t: Vec3,
        width: u32,
        height: u32,
    ) -> Result<Camera, CameraError> {
        if k.iter().any(|v| !v.is_finite()) {
            return Err(CameraError::NonFinite { field: "K" });
        }
        if dist.iter().any(|v| !v.is_finite()) {
            return Err(CameraError::NonFinite { field: "dist" });
        }
        if r.iter().any(|v| !v.is_finite()) {
            return Err(CameraError::NonFinite { field: "R" });
        }
        if t.iter().any(|v| !v.is_finite()) {
            return Err(CameraError::NonFinite { field: "t" });
        }
        let last_row_ok = k[(2, 0)] == 0.0 && k[(2, 1)] == 0.0 && k[(2, 2)] == 1.0;
        if !last_row_ok || k[(0, 0)] == 0.0 || k[(1, 1)] == 0.0 || k[(1, 0)] != 0.0 {
            return Err(CameraError::SingularK);
        }
        let orthogonality_error = (r.transpose() * r - Mat3::identity()).abs().max();
        let det = r.determinant();
        if orthogonality_error > Self::ROTATION_TOLERANCE || (det - 1.0).abs() > 1e-6 {
            return Err(CameraError::NotRotation {
                orthogonality_error,
                det,
            });
        }
        if width == 0 || height == 0 {
            return Err(CameraError::ImageSize { width, height });
        }
        Ok(Camera {
            k,
            dist,
            r,
            t,
            width,
            height,
        })
    }

    /// A camera at `eye` looking at `target`, rolled so that the world direction `up` appears
    /// up in the image (OpenCV axes: x right, y down, z forward). Convenient for synthetic scenes,
    /// tests and benchmarks, where a pose is easier to state than `R` and `t`.
    pub fn look_at(
        k: Mat3,
        dist: [Real; 5],
        eye: &Vec3,
        target: &Vec3,
        up: &Vec3,
        width: u32,
        height: u32,
    ) -> Result<Camera, CameraError> {
        let forward = (target - eye)
            .try_normalize(Real::EPSILON)
            .ok_or(CameraError::DegenerateLookAt)?;
        let right = forward
            .cross(up)
            .try_normalize(Real::EPSILON)
            .ok_or(CameraError::DegenerateLookAt)?;
        let down = forward.cross(&right);
        let r = Mat3::from_rows(&[right.transpose(), down.transpose(), forward.transpose()]);
        let t = -(r * eye);
        Camera::new(k, dist, r, t, width, height)
    }

    /// Intrinsic matrix `K`.
    pub fn k(&self) -> &Mat3 {
        &self.k
    }

    /// Distortion `(k1, k2, p1, p2, k3)`.
    pub fn dist(&self) -> &[Real; 5] {
        &self.dist
    }

    /// World → camera rotation.
    pub fn r(&self) -> &Mat3 {
        &self.r
    }

    /// World → camera translation.
    pub fn t(&self) -> &Vec3 {
        &self.t
    }

    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// World point in camera coordinates.
    pub fn to_camera(&self, p: &Vec3) -> Vec3 {
        self.r * p + self.t
    }

    /// Camera centre in world coordinates.
    pub fn centre(&self) -> Vec3 {
        -(self.r.transpose() * self.t)
    }

    /// Smallest camera-space depth that still projects; nearer points (and those behind the
    /// camera) have no image, as in `project`'s `None`.
    pub const MIN_DEPTH: Real = 1e-9;

    /// Projects a world point to pixels as `cv::projectPoints` does; `None` when the point is not
    /// in front of the camera (z_cam ≤ [`Camera::MIN_DEPTH`]) or is not finite.
    ///
    /// Like OpenCV, only `fx, fy, cx, cy` of `K` are used: `cv::projectPoints` ignores the skew
    /// `K[0][1]`, and matching it bit for bit matters more than honouring a term no calibration
    /// we load ever sets.
    #[inline]
    pub fn project(&self, p: &Vec3) -> Option<Point2> {
        self.project_camera(&self.to_camera(p))
    }

    /// Projects every point of `points` into `out` (cleared first, so its capacity is reused):
    /// `out[i]` is `project(&points[i])`.
    pub fn project_all(&self, points: &[Vec3], out: &mut Vec<Option<Point2>>) {
        out.clear();
        out.extend(points.iter().map(|p| self.project(p)));
    }

    /// Distortion and intrinsics applied to a point already in camera coordinates.
    #[inline]
    fn project_camera(&self, c: &Vec3) -> Option<Point2> {
        // A NaN depth (from a NaN position) has no image either.
        if c.z.is_nan() || c.z <= Self::MIN_DEPTH {
            return None;
        }
        let inv_z = 1.0 / c.z;
        let (x, y) = (c.x * inv_z, c.y * inv_z);
        let [k1, k2, p1, p2, k3] = self.dist;
        let r2 = x * x + y * y;
        // Same term order as OpenCV's `cvProjectPoints2Internal`, so rounding agrees too.
        let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
        let a1 = 2.0 * x * y;
        let a2 = r2 + 2.0 * x * x;
        let a3 = r2 + 2.0 * y * y;
        let xd = x * radial + p1 * a1 + p2 * a2;
        let yd = y * radial + p1 * a3 + p2 * a1;
        let (fx, fy) = (self.k[(0, 0)], self.k[(1, 1)]);
        let (cx, cy) = (self.k[(0, 2)], self.k[(1, 2)]);
        let (u, v) = (xd * fx + cx, yd * fy + cy);
        if u.is_finite() && v.is_finite() {
            Some(Point2::new(u, v))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn identity_camera(dist: [Real; 5]) -> Camera {
        let k = Mat3::new(500.0, 0.0, 320.0, 0.0, 480.0, 240.0, 0.0, 0.0, 1.0);
        Camera::new(k, dist, Mat3::identity(), Vec3::zeros(), 640, 480).expect("valid camera")
    }

    #[test]
    fn optical_axis_projects_to_the_principal_point() {
        let cam = identity_camera([-0.3, 0.1, 0.01, -0.02, -0.02]);
        let p = cam.project(&Vec3::new(0.0, 0.0, 3.0)).expect("in front");
        assert_eq!((p.x, p.y), (320.0, 240.0));
    }

    #[test]
    fn points_behind_or_on_the_camera_plane_have_no_image() {
        let cam = identity_camera([0.0; 5]);
        assert_eq!(cam.project(&Vec3::new(0.1, 0.2, -1.0)), None);
        assert_eq!(cam.project(&Vec3::new(0.1, 0.2, 0.0)), None);
        assert_eq!(cam.project(&Vec3::new(0.1, 0.2, Camera::MIN_DEPTH)), None);
        assert_eq!(cam.project(&Vec3::new(0.0, 0.0, Real::NAN)), None);
        assert!(cam.project(&Vec3::new(0.1, 0.2, 2e-9)).is_some());
    }

    #[test]
    fn translation_moves_the_camera_not_the_world() {
        // Camera 2 m behind the origin along −z, looking down +z: the origin is 2 m ahead.
        let k = Mat3::new(500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0);
        let cam = Camera::new(
            k,
            [0.0; 5],
            Mat3::identity(),
            Vec3::new(0.0, 0.0, 2.0),
            640,
            480,
        )
        .expect("valid camera");
        let p = cam.project(&Vec3::new(0.4, -0.2, 0.0)).expect("in front");
        assert!((p.x - (320.0 + 500.0 * 0.2)).abs() < 1e-12, "{p}");
        assert!((p.y - (240.0 - 500.0 * 0.1)).abs() < 1e-12, "{p}");
        assert!((cam.centre() - Vec3::new(0.0, 0.0, -2.0)).norm() < 1e-15);
    }

    #[test]
    fn look_at_puts_the_target_at_the_principal_point_and_up_at_the_top() {
        let k = Mat3::new(500.0, 0.0, 320.0, 0.0, 500.0, 240.0, 0.0, 0.0, 1.0);
        let (eye, target) = (Vec3::new(1.0, 2.0, -2.5), Vec3::new(0.5, 0.1, 0.5));
        let cam = Camera::look_at(k, [0.0; 5], &eye, &target, &Vec3::y(), 640, 480)
            .expect("valid camera");
        let p = cam.project(&target).expect("in front");
        assert!(
            (p.x - 320.0).abs() < 1e-9 && (p.y - 240.0).abs() < 1e-9,
            "{p}"
        );
        let above = cam.project(&(target + Vec3::y() * 0.1)).expect("in front");
        assert!(above.y < 240.0, "{above}");
        assert!((cam.centre() - eye).norm() < 1e-12);
        let straight_down =
            Camera::look_at(k, [0.0; 5], &eye, &(eye - Vec3::y()), &Vec3::y(), 640, 480);
        assert_eq!(straight_down, Err(CameraError::DegenerateLookAt));
    }

    #[test]
    fn project_all_matches_project_and_reuses_the_buffer() {
        let cam = identity_camera([-0.2, 0.05, 0.0, 0.0, 0.0]);
        let pts = [
            Vec3::new(0.1, 0.0, 1.0),
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(-0.3, 0.2, 2.0),
        ];
        let mut out = vec![None; 10];
        cam.project_all(&pts, &mut out);
        assert_eq!(out.len(), 3);
        for (p, q) in pts.iter().zip(&out) {
            assert_eq!(cam.project(p), *q);
        }
    }
}
