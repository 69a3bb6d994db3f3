use super::surface::SurfaceRaster;
use super::{BitMask, PixelBox};
use crate::camera::Camera;
use crate::math::{Real, Vec3};

/// Where a cloth carries its print, over its texture square: `size × size` texels over
/// (u, v) ∈ [0, 1]², set where the print is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PrintMap {
    texels: BitMask,
}

/// Texels along each side of a [`PrintMap`] read off a frame: about 4 mm for a 1 m cloth, finer
/// than the smallest dots of a print a camera resolves.
pub const PRINT_MAP_SIZE: u32 = 256;

impl PrintMap {
    /// The map of `texels` (square; row `v`, column `u`).
    pub fn new(texels: BitMask) -> PrintMap {
        PrintMap { texels }
    }

    /// Reads the print of a flat cloth off observed print masks: each texel's point on the
    /// cloth (`at(u, v)`, world coordinates) is projected into every camera of `views` whose
    /// silhouette holds it, and the texel is print where at least half of those cameras see
    /// print. A texel no camera sees stays plain.
    pub fn read<'a>(
        views: impl IntoIterator<Item = (&'a Camera, &'a BitMask, &'a BitMask)> + Clone,
        at: impl Fn(Real, Real) -> Vec3,
    ) -> PrintMap {
        let n = PRINT_MAP_SIZE;
        let texels = BitMask::from_fn(n, n, |a, b| {
            let p = at(
                (Real::from(a) + 0.5) / Real::from(n),
                (Real::from(b) + 0.5) / Real::from(n),
            );
            let (mut seen, mut print) = (0u32, 0u32);
            for (camera, silhouette, printed) in views.clone() {
                let Some(q) = camera.project(&p) else {
                    continue;
                };
                let (x, y) = (q.x.floor(), q.y.floor());
                let (w, h) = (Real::from(camera.width()), Real::from(camera.height()));
                if !(x >= 0.0 && y >= 0.0 && x < w && y < h) {
                    continue;
                }
                let (x, y) = (x as u32, y as u32);
                if silhouette.get(x, y) {
                    seen += 1;
                    print += u32::from(printed.get(x, y));
                }
            }
            seen > 0 && 2 * print >= seen
        });
        PrintMap { texels }
    }

    /// Whether the print covers `(u, v)` (clamped into the texture square).
    #[inline]
    pub fn get(&self, u: Real, v: Real) -> bool {
        let n = self.texels.width();
        let (x, y) = (texel(u, n) as usize, texel(v, n) as usize);
        let words = self.texels.words();
        words
            .get(y * self.texels.words_per_row() + x / 64)
            .is_some_and(|w| w >> (x % 64) & 1 == 1)
    }
}

/// The texel of `t` along a side of `n`: `t · n` truncated towards zero and clamped to
/// `0..n`, NaN to 0. Clamped before the conversion, the value needs none of the saturating
/// conversion's checks, which ran on every pixel of every trial's print.
#[inline]
fn texel(t: Real, n: u32) -> u32 {
    // `max` gives 0 for NaN.
    (t * Real::from(n))
        .max(0.0)
        .min(Real::from(n.saturating_sub(1))) as u32
}

/// Renders where a mesh shows its print: the pixels whose nearest surface is print in a
/// [`PrintMap`]. Coverage is the silhouette rasteriser's.
#[derive(Clone, Debug)]
pub struct PrintRenderer {
    surface: SurfaceRaster,
    print: BitMask,
}

impl Default for PrintRenderer {
    fn default() -> Self {
        PrintRenderer::new()
    }
}

impl PrintRenderer {
    /// A renderer; the first call sizes the buffers.
    pub fn new() -> PrintRenderer {
        PrintRenderer {
            surface: SurfaceRaster::new(),
            print: BitMask::new(0, 0),
        }
    }

    /// The print mask of the mesh (`positions`, `uvs` per vertex, `triangles`) as `camera`
    /// sees it, and a box holding all of it.
    pub fn render(
        &mut self,
        camera: &Camera,
        positions: &[Vec3],
        uvs: &[(Real, Real)],
        triangles: &[[u32; 3]],
        map: &PrintMap,
    ) -> (&BitMask, PixelBox) {
        let last = self.surface.bbox;
        if self.surface.begin(camera, positions) {
            self.print = BitMask::new(camera.width(), camera.height());
        } else {
            self.print.clear_box(&last);
        }
        for tri in triangles {
            let Some(corners) = self.surface.corners(positions, uvs, tri) else {
                continue;
            };
            self.surface
                .fill_stepped(&corners, &mut self.print, |u, v| map.get(u, v));
        }
        (&self.print, self.surface.bbox)
    }

    /// The pixels the last call's mesh covers: its silhouette, as
    /// [`SilhouetteRenderer`](super::SilhouetteRenderer) renders it for the same mesh and
    /// camera.
    pub fn coverage(&self) -> &BitMask {
        &self.surface.coverage
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ClothGrid, Pose};
    use crate::raster::silhouette_renderer::tests::overhead_camera;
    use crate::raster::{MaskScore, SilhouetteRenderer};

    /// A print of bands that no half turn maps onto itself.
    fn bands() -> PrintMap {
        let n = PRINT_MAP_SIZE;
        PrintMap::new(BitMask::from_fn(n, n, |a, b| {
            (a / 16 + b / 24) % 3 == 0 && a < 7 * n / 8
        }))
    }

    struct Flat {
        positions: Vec<Vec3>,
        uvs: Vec<(Real, Real)>,
        triangles: Vec<[u32; 3]>,
        pose: Pose,
        side: Real,
    }

    /// A 0.8 m cloth of 9 × 9 particles flat under the overhead camera.
    fn flat() -> Flat {
        let side = 0.8;
        let grid = ClothGrid::new(9, 9, side, side);
        let pose = Pose {
            origin: [-side / 2.0, 0.0, -side / 2.0],
            yaw_deg: 0.0,
        };
        Flat {
            positions: grid.flat_positions(&pose),
            uvs: grid.uvs(),
            triangles: grid.triangles(),
            pose,
            side,
        }
    }

    #[test]
    fn a_print_read_off_a_flat_cloth_renders_back_as_it_was_seen() {
        let cam = overhead_camera();
        let cloth = flat();
        let mut renderer = PrintRenderer::new();
        let (seen, bbox) = renderer.render(
            &cam,
            &cloth.positions,
            &cloth.uvs,
            &cloth.triangles,
            &bands(),
        );
        let seen = seen.clone();
        let mut silhouettes = SilhouetteRenderer::new();
        let (silhouette, silhouette_box) =
            silhouettes.render(&cam, &cloth.positions, &cloth.triangles);
        let silhouette = silhouette.clone();
        assert_eq!(
            bbox, silhouette_box,
            "the print covers the silhouette's pixels"
        );
        let printed = seen.count_ones();
        assert!(printed > 1000, "the print shows: {printed} pixels");

        let origin = Vec3::from(cloth.pose.origin);
        let (u, v) = (
            cloth.pose.u_axis() * cloth.side,
            cloth.pose.v_axis() * cloth.side,
        );
        let read = PrintMap::read([(&cam, &silhouette, &seen)], |a, b| origin + u * a + v * b);
        let (again, _) =
            renderer.render(&cam, &cloth.positions, &cloth.uvs, &cloth.triangles, &read);
        let score = MaskScore::within(again, &seen, &bbox).unwrap();
        // Only the bands' edges may move, by the texels' resampling.
        assert!(
            (score.xor as Real) < 0.1 * printed as Real,
            "{} of {printed} print pixels differ",
            score.xor
        );
    }

    /// `texel` picks the texel a saturating conversion then a clamp would, everywhere.
    #[test]
    fn texels_truncate_and_clamp_as_a_saturating_conversion_would() {
        let n = PRINT_MAP_SIZE;
        let saturating = |t: Real| ((t * Real::from(n)) as i64).clamp(0, i64::from(n) - 1) as u32;
        let special = [
            Real::NAN,
            Real::INFINITY,
            Real::NEG_INFINITY,
            -0.0,
            0.0,
            1.0,
            1.0 - Real::EPSILON,
            255.999 / 256.0,
            -0.5 / 256.0,
            -1.0 / 256.0,
            1e300,
            -1e300,
        ];
        let sweep = (-4000..4000).map(|k| Real::from(k) * 0.000_61);
        for t in special.into_iter().chain(sweep) {
            assert_eq!(texel(t, n), saturating(t), "t = {t}");
        }
    }

    #[test]
    fn a_half_turn_keeps_the_silhouette_but_not_the_print() {
        let cam = overhead_camera();
        let cloth = flat();
        let turned: Vec<Vec3> = cloth.positions.iter().rev().copied().collect();
        let mut silhouettes = SilhouetteRenderer::new();
        let straight = silhouettes
            .render(&cam, &cloth.positions, &cloth.triangles)
            .0
            .clone();
        let (half_turn, bbox) = silhouettes.render(&cam, &turned, &cloth.triangles);
        assert_eq!(
            MaskScore::within(half_turn, &straight, &bbox).unwrap().xor,
            0
        );

        let mut renderer = PrintRenderer::new();
        let map = bands();
        let (print, bbox) =
            renderer.render(&cam, &cloth.positions, &cloth.uvs, &cloth.triangles, &map);
        let print = print.clone();
        let (turned_print, _) = renderer.render(&cam, &turned, &cloth.uvs, &cloth.triangles, &map);
        let score = MaskScore::within(turned_print, &print, &bbox).unwrap();
        assert!(
            score.xor as Real > 0.3 * print.count_ones() as Real,
            "the half turn moved only {} of {} print pixels",
            score.xor,
            print.count_ones()
        );
    }

    /// The coverage a print render leaves is the silhouette of the same mesh, pixel for
    /// pixel, on folded and crumpled cloths partly out of the image, from one call to the
    /// next: the fit error reads each view's silhouette off it.
    #[test]
    fn the_print_covers_exactly_the_silhouette() {
        let cam = overhead_camera();
        let cloth = flat();
        let map = bands();
        let (mut prints, mut silhouettes) = (PrintRenderer::new(), SilhouetteRenderer::new());
        for step in 0..40 {
            let t = Real::from(step) * 0.29;
            let shift = Vec3::new(0.45 * libm::sin(t), 0.0, 0.35 * libm::cos(1.3 * t));
            let crumpled: Vec<Vec3> = cloth
                .positions
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let i = i as Real;
                    // Folded over along x for half the steps, lifted in waves throughout.
                    let x = if step % 2 == 0 && p.x > 0.1 {
                        0.2 - p.x
                    } else {
                        p.x
                    };
                    let lift = 0.15 * libm::sin(3.0 * p.x + t) * libm::cos(2.0 * p.z - t);
                    Vec3::new(x, lift.abs() + 0.01 * libm::sin(i), p.z) + shift
                })
                .collect();
            let (silhouette, silhouette_box) =
                silhouettes.render(&cam, &crumpled, &cloth.triangles);
            let (_, print_box) = prints.render(&cam, &crumpled, &cloth.uvs, &cloth.triangles, &map);
            assert_eq!(print_box, silhouette_box, "step {step}");
            assert!(
                silhouette.count_ones() > 0,
                "step {step}: the cloth is seen"
            );
            assert_eq!(
                MaskScore::within(prints.coverage(), silhouette, &silhouette_box)
                    .unwrap()
                    .xor,
                0,
                "step {step}"
            );
            assert_eq!(prints.coverage().count_ones(), silhouette.count_ones());
        }
    }
}
