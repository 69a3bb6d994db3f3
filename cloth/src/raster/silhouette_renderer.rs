use super::{rasterize_triangles, BitMask, PixelBox};
use crate::camera::Camera;
use crate::math::{Point2, Vec3};

/// Projects and rasterises a mesh into a silhouette, reusing its buffers from call to call.
///
/// Only the box touched by the previous call is cleared, so a call costs in proportion to the
/// silhouette, not the image. Keep one renderer per camera: a change of image size reallocates
/// the mask.
///
/// ```
/// use clothfit_cloth::camera::Camera;
/// use clothfit_cloth::math::{Mat3, Vec3};
/// use clothfit_cloth::model::{ClothGrid, Pose};
/// use clothfit_cloth::raster::{ObservedMask, SilhouetteRenderer};
///
/// let k = Mat3::new(300.0, 0.0, 159.5, 0.0, 300.0, 119.5, 0.0, 0.0, 1.0);
/// let eye = Vec3::new(0.5, 1.5, -1.5);
/// let cam = Camera::look_at(k, [0.0; 5], &eye, &Vec3::new(0.5, 0.0, 0.5), &Vec3::y(), 320, 240)?;
/// let grid = ClothGrid::new(10, 10, 1.0, 1.0);
/// let positions = grid.flat_positions(&Pose::default());
///
/// let mut renderer = SilhouetteRenderer::new();
/// let (mask, bbox) = renderer.render(&cam, &positions, &grid.triangles());
/// assert!(!bbox.is_empty());
/// let observed = ObservedMask::new(mask.clone());
/// let score = observed.score(mask, &bbox)?;
/// assert_eq!(score.xor, 0);
/// assert_eq!(score.iou(), 1.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
pub struct SilhouetteRenderer {
    projected: Vec<Option<Point2>>,
    mask: BitMask,
    bbox: PixelBox,
}

impl Default for SilhouetteRenderer {
    fn default() -> Self {
        SilhouetteRenderer::new()
    }
}

impl SilhouetteRenderer {
    /// A renderer with empty buffers; the first call sizes them.
    pub fn new() -> SilhouetteRenderer {
        SilhouetteRenderer {
            projected: Vec::new(),
            mask: BitMask::new(0, 0),
            bbox: PixelBox::EMPTY,
        }
    }

    /// Renders the silhouette of `triangles` (indices into `positions`, world coordinates) as
    /// `camera` sees it, returning the mask and the box holding all its set pixels.
    pub fn render(
        &mut self,
        camera: &Camera,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
    ) -> (&BitMask, PixelBox) {
        if (self.mask.width(), self.mask.height()) != (camera.width(), camera.height()) {
            self.mask = BitMask::new(camera.width(), camera.height());
        } else {
            self.mask.clear_box(&self.bbox);
        }
        camera.project_all(positions, &mut self.projected);
        self.bbox = rasterize_triangles(&self.projected, triangles, &mut self.mask);
        (&self.mask, self.bbox)
    }

    /// The last rendered mask.
    pub fn mask(&self) -> &BitMask {
        &self.mask
    }

    /// The box holding every set pixel of the last rendered mask.
    pub fn bbox(&self) -> PixelBox {
        self.bbox
    }

    /// The vertices of the last call, in pixels (`None` behind the camera).
    pub fn projected(&self) -> &[Option<Point2>] {
        &self.projected
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::math::{Mat3, Real};
    use crate::model::{ClothGrid, Pose};

    /// A distorted camera 2 m above the origin, looking straight down (+z_cam = −y_world).
    pub(crate) fn overhead_camera() -> Camera {
        let k = Mat3::new(300.0, 0.0, 100.5, 0.0, 300.0, 80.5, 0.0, 0.0, 1.0);
        let r = Mat3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0);
        Camera::new(
            k,
            [-0.2, 0.05, 0.001, 0.0, 0.0],
            r,
            Vec3::new(0.0, 0.0, 2.0),
            200,
            160,
        )
        .expect("valid camera")
    }

    #[test]
    fn clearing_only_the_last_box_matches_a_fresh_mask() {
        let cam = overhead_camera();
        let grid = ClothGrid::new(6, 5, 0.8, 0.6);
        let tris = grid.triangles();
        let mut renderer = SilhouetteRenderer::new();
        let mut projected = Vec::new();
        let mut visible = 0;
        for step in 0..60 {
            let t = step as Real * 0.37;
            let pose = Pose {
                origin: [
                    0.3 * libm::sin(t) - 0.4,
                    0.0,
                    0.25 * libm::cos(1.3 * t) - 0.3,
                ],
                yaw_deg: 17.0 * t,
            };
            let mut pos = grid.flat_positions(&pose);
            for (i, p) in pos.iter_mut().enumerate() {
                p.y = 0.3 * libm::sin((i as Real) * 0.7 + t).abs();
            }
            // Every few steps the cloth leaves the image entirely.
            if step % 7 == 3 {
                pos.iter_mut().for_each(|p| p.x += 5.0);
            }
            let (mask, bbox) = renderer.render(&cam, &pos, &tris);
            let mut fresh = BitMask::new(cam.width(), cam.height());
            cam.project_all(&pos, &mut projected);
            let fresh_box = rasterize_triangles(&projected, &tris, &mut fresh);
            assert_eq!(mask, &fresh, "step {step}");
            assert_eq!(bbox, fresh_box, "step {step}");
            assert_eq!(bbox, fresh.bounding_box(), "step {step}");
            visible += usize::from(!bbox.is_empty());
        }
        assert!(visible >= 40, "only {visible} of 60 renders saw the cloth");
    }

    #[test]
    fn buffers_are_reused_after_the_first_call() {
        let cam = overhead_camera();
        let grid = ClothGrid::new(8, 8, 0.6, 0.6);
        let tris = grid.triangles();
        let mut renderer = SilhouetteRenderer::new();
        let mut pos = grid.flat_positions(&Pose {
            origin: [-0.3, 0.0, -0.3],
            yaw_deg: 0.0,
        });
        renderer.render(&cam, &pos, &tris);
        let (projected, mask) = (
            renderer.projected().as_ptr(),
            renderer.mask().row(0).as_ptr(),
        );
        for step in 0..10 {
            pos.iter_mut().for_each(|p| p.x += 0.01 * step as Real);
            renderer.render(&cam, &pos, &tris);
            assert_eq!(renderer.projected().as_ptr(), projected);
            assert_eq!(renderer.mask().row(0).as_ptr(), mask);
        }
    }

    #[test]
    fn a_new_image_size_reallocates() {
        let cam = overhead_camera();
        let grid = ClothGrid::new(3, 3, 0.4, 0.4);
        let pos = grid.flat_positions(&Pose {
            origin: [-0.2, 0.0, -0.2],
            yaw_deg: 0.0,
        });
        let mut renderer = SilhouetteRenderer::new();
        let (_, b) = renderer.render(&cam, &pos, &grid.triangles());
        assert!(!b.is_empty());
        let small = Camera::new(*cam.k(), *cam.dist(), *cam.r(), *cam.t(), 100, 90).expect("valid");
        let (mask, _) = renderer.render(&small, &pos, &grid.triangles());
        assert_eq!((mask.width(), mask.height()), (100, 90));
    }
}
