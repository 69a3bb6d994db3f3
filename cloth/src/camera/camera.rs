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

    /// Projects a world point to pixels as `cv::projectPoints` does; `None` when the point is not
    /// in front of the camera (z_cam ≤ 1e-9).
    pub fn project(&self, p: &Vec3) -> Option<Point2> {
        let _ = p;
        todo!("projection with distortion")
    }
}
