use super::rasterize::triangle_spans;
use super::{BitMask, PixelBox};
use crate::camera::Camera;
use crate::math::{Point2, Real, Vec3};

/// A z-buffered rasteriser of a textured mesh for renderers that draw what lies on the cloth
/// (its colours, its print): it finds, per pixel, the nearest surface's texture coordinates.
///
/// Coverage is the silhouette rasteriser's, so a pixel shows cloth exactly when
/// [`SilhouetteRenderer`](super::SilhouetteRenderer) sets it for the same mesh and camera.
#[derive(Clone, Debug)]
pub(super) struct SurfaceRaster {
    projected: Vec<Option<Point2>>,
    /// Per vertex: camera-space depth.
    depth: Vec<Real>,
    /// Per pixel: 1 / depth of the nearest surface drawn so far (0: none).
    pub(super) inverse_depth: Vec<Real>,
    pub(super) coverage: BitMask,
    pub(super) bbox: PixelBox,
}

/// One corner of a triangle as it is drawn.
#[derive(Clone, Copy)]
pub(super) struct Corner {
    pub(super) world: Vec3,
    pub(super) pixel: Point2,
    pub(super) depth: Real,
    pub(super) uv: (Real, Real),
}

impl SurfaceRaster {
    pub(super) fn new() -> SurfaceRaster {
        SurfaceRaster {
            projected: Vec::new(),
            depth: Vec::new(),
            inverse_depth: Vec::new(),
            coverage: BitMask::new(0, 0),
            bbox: PixelBox::EMPTY,
        }
    }

    /// Sizes the buffers for `camera` (returning true) or clears the last call's box, and
    /// projects `positions`.
    pub(super) fn begin(&mut self, camera: &Camera, positions: &[Vec3]) -> bool {
        let (width, height) = (camera.width(), camera.height());
        let resized = (self.coverage.width(), self.coverage.height()) != (width, height);
        if resized {
            self.inverse_depth = vec![0.0; width as usize * height as usize];
            self.coverage = BitMask::new(width, height);
        } else {
            let b = self.bbox;
            self.coverage.clear_box(&b);
            let row = width as usize;
            for y in b.y0 as usize..b.y1 as usize {
                self.inverse_depth[y * row + b.x0 as usize..y * row + b.x1 as usize].fill(0.0);
            }
        }
        self.bbox = PixelBox::EMPTY;
        camera.project_all(positions, &mut self.projected);
        self.depth.clear();
        self.depth
            .extend(positions.iter().map(|p| camera.to_camera(p).z));
        resized
    }

    /// The corners of `tri`, or `None` when it is not drawn (a vertex behind the camera or an
    /// index out of range of `positions` or `uvs`).
    pub(super) fn corners(
        &self,
        positions: &[Vec3],
        uvs: &[(Real, Real)],
        tri: &[u32; 3],
    ) -> Option<[Corner; 3]> {
        let corner = |i: u32| {
            let i = i as usize;
            Some(Corner {
                world: *positions.get(i)?,
                pixel: (*self.projected.get(i)?)?,
                depth: *self.depth.get(i)?,
                uv: *uvs.get(i)?,
            })
        };
        Some([corner(tri[0])?, corner(tri[1])?, corner(tri[2])?])
    }

    /// Draws one triangle: marks its coverage and calls `pixel(index, u, v)` for each pixel
    /// (row-major index) where it is the nearest surface so far.
    pub(super) fn fill(
        &mut self,
        corners: &[Corner; 3],
        width: u32,
        height: u32,
        mut pixel: impl FnMut(usize, Real, Real),
    ) {
        let [a, b, c] = corners.map(|k| k.pixel);
        let area2 = edge(&a, &b, &c);
        let Self {
            inverse_depth,
            coverage,
            ..
        } = self;
        let box_ = triangle_spans(a, b, c, width, height, |y, x0, x1| {
            coverage.set_span(y, x0, x1);
            let centre_y = y as Real + 0.5;
            for x in x0..x1 {
                let q = Point2::new(x as Real + 0.5, centre_y);
                // Screen-space barycentrics, clamped: a covered centre may lie a rounding
                // error outside the triangle (the rasteriser's edge tolerance).
                let la = (edge(&b, &c, &q) / area2).max(0.0);
                let lb = (edge(&c, &a, &q) / area2).max(0.0);
                let lc = (edge(&a, &b, &q) / area2).max(0.0);
                let sum = la + lb + lc;
                // Only absurd coordinates (near `MAX_COORDINATE`) lose every weight; the pixel
                // is covered all the same, so it still gets the cloth.
                let l = if sum > 0.0 {
                    [la / sum, lb / sum, lc / sum]
                } else {
                    [1.0 / 3.0; 3]
                };
                // Perspective-correct: 1/z and uv/z are affine in undistorted image space.
                // Distortion bends that slightly across a triangle; at cloth-cell size the
                // error is a fraction of a texel.
                let w: Real = (0..3).map(|k| l[k] / corners[k].depth).sum();
                let i = y as usize * width as usize + x as usize;
                // Depths are finite and positive, so `w` is too: a plain compare will do.
                if w <= inverse_depth[i] {
                    continue;
                }
                inverse_depth[i] = w;
                let (mut u, mut v) = (0.0, 0.0);
                for k in 0..3 {
                    let weight = l[k] / corners[k].depth;
                    u += weight * corners[k].uv.0;
                    v += weight * corners[k].uv.1;
                }
                pixel(i, u / w, v / w);
            }
        });
        self.bbox = self.bbox.union(&box_);
    }

    /// [`fill`](Self::fill) for a mask: sets each pixel of `mask` where the triangle is the
    /// nearest surface so far to `bit(u, v)`, with 1/z, u/z and v/z stepped along each row
    /// instead of evaluated from barycentrics at every pixel (the same perspective-correct
    /// coordinates up to rounding, in a fraction of the time), for renderers that run on every
    /// trial (the print). A row's bits are gathered in a register and written a word at a
    /// time: set one by one, each pixel's read and write of the word waited for the last's.
    /// `fill` stays as it is for the colour frames, which are written to disk.
    pub(super) fn fill_stepped(
        &mut self,
        corners: &[Corner; 3],
        mask: &mut BitMask,
        bit: impl Fn(Real, Real) -> bool,
    ) {
        let (width, height) = (mask.width(), mask.height());
        let [a, b, c] = corners.map(|k| k.pixel);
        let area2 = edge(&a, &b, &c);
        // Each attribute f = Σ l_k f_k is affine in the pixel: its value at (x, y) and its
        // step along x follow from the barycentrics' gradients.
        let attributes = corners.map(|k| {
            let w = 1.0 / k.depth;
            [w, k.uv.0 * w, k.uv.1 * w]
        });
        let weights = |q: &Point2| {
            [
                edge(&b, &c, q) / area2,
                edge(&c, &a, q) / area2,
                edge(&a, &b, q) / area2,
            ]
        };
        let step = [-(c.y - b.y), -(a.y - c.y), -(b.y - a.y)].map(|d| d / area2);
        let along = |l: [Real; 3], k: usize| {
            l[0] * attributes[0][k] + l[1] * attributes[1][k] + l[2] * attributes[2][k]
        };
        let dx = [along(step, 0), along(step, 1), along(step, 2)];
        let Self {
            inverse_depth,
            coverage,
            ..
        } = self;
        let box_ = triangle_spans(a, b, c, width, height, |y, x0, x1| {
            coverage.set_span(y, x0, x1);
            let l = weights(&Point2::new(x0 as Real + 0.5, y as Real + 0.5));
            let (mut w, mut uw, mut vw) = (along(l, 0), along(l, 1), along(l, 2));
            let depth = &mut inverse_depth[y as usize * width as usize..][..x1 as usize];
            let words = mask.row_mut(y);
            // The word being gathered: which of its bits this span drew, and their values.
            let (mut word, mut drawn, mut set) = (x0 as usize / 64, 0u64, 0u64);
            for x in x0..x1 {
                let (index, shift) = (x as usize / 64, x % 64);
                if index != word {
                    words[word] = words[word] & !drawn | set;
                    (word, drawn, set) = (index, 0, 0);
                }
                // A centre a rounding error outside the triangle may step past its depth range;
                // a non-positive w is no surface.
                let nearest = &mut depth[x as usize];
                if w > *nearest {
                    *nearest = w;
                    let z = 1.0 / w;
                    drawn |= 1 << shift;
                    set |= u64::from(bit(uw * z, vw * z)) << shift;
                }
                (w, uw, vw) = (w + dx[0], uw + dx[1], vw + dx[2]);
            }
            words[word] = words[word] & !drawn | set;
        });
        self.bbox = self.bbox.union(&box_);
    }
}

/// Twice the signed area of (a, b, q): the edge function, also the unnormalised barycentric of
/// the vertex opposite the edge a–b.
#[inline]
fn edge(a: &Point2, b: &Point2, q: &Point2) -> Real {
    (b.x - a.x) * (q.y - a.y) - (b.y - a.y) * (q.x - a.x)
}
