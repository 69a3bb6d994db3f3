use image::RgbImage;

use super::surface::{Corner, SurfaceRaster};
use super::{BitMask, DotTexture, DotTextureParams, PixelBox};
use crate::camera::Camera;
use crate::math::{Real, Vec3};

/// Settings of a [`TexturedRenderer`]. Plain data with defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct TexturedParams {
    /// The print on the cloth (its seed also seeds the background noise).
    pub texture: DotTextureParams,
    /// Direction towards the light, world coordinates (normalised on use). Default
    /// (0.4, 1, 0.3): high and to one side, so that no fold of a cloth on the ground is lit
    /// head-on from every camera.
    pub light: Vec3,
    /// Brightness of a surface facing away from the light, as a fraction of full light, in
    /// [0, 1]. Default 0.3. Lower values make folds darker and shadowed sides harder to track.
    pub ambient: Real,
    /// Background colour, 8-bit RGB. Default mid grey (118, 118, 118).
    pub background: [u8; 3],
    /// Amplitude of the background's per-pixel noise, 8-bit levels. Default 0 (plain), which
    /// keeps frames small on disk (noise of 3 levels makes a 640×480 PNG about 420 KB).
    pub background_noise: u8,
}

impl Default for TexturedParams {
    fn default() -> Self {
        TexturedParams {
            texture: DotTextureParams::default(),
            light: Vec3::new(0.4, 1.0, 0.3),
            ambient: 0.3,
            background: [118, 118, 118],
            background_noise: 0,
        }
    }
}

/// Renders a textured, shaded cloth over a plain background: the colour frames a camera would
/// record of a printed cloth, for feature trackers.
///
/// Coverage is the silhouette rasteriser's: a pixel shows cloth exactly when
/// [`SilhouetteRenderer`](super::SilhouetteRenderer) sets it for the same mesh and camera
/// ([`coverage`](Self::coverage) is that mask). Vertices are projected with the camera's
/// distortion and triangles filled in distorted image space, as for the silhouettes. A z-buffer
/// on camera depth resolves folds; each triangle is shaded with two-sided Lambert lighting on
/// its own normal, so folds show as facets of different brightness.
///
/// ```
/// use clothfit_cloth::camera::Camera;
/// use clothfit_cloth::math::{Mat3, Vec3};
/// use clothfit_cloth::model::{ClothGrid, Pose};
/// use clothfit_cloth::raster::{SilhouetteRenderer, TexturedParams, TexturedRenderer};
///
/// let k = Mat3::new(300.0, 0.0, 159.5, 0.0, 300.0, 119.5, 0.0, 0.0, 1.0);
/// let eye = Vec3::new(0.5, 1.5, -1.5);
/// let cam = Camera::look_at(k, [0.0; 5], &eye, &Vec3::new(0.5, 0.0, 0.5), &Vec3::y(), 320, 240)?;
/// let grid = ClothGrid::new(10, 10, 1.0, 1.0);
/// let positions = grid.flat_positions(&Pose::default());
/// let uvs = grid.uvs();
///
/// let mut renderer = TexturedRenderer::new(TexturedParams::default());
/// let image = renderer.render(&cam, &positions, &uvs, &grid.triangles());
/// assert_eq!(image.dimensions(), (320, 240));
/// let mut silhouette = SilhouetteRenderer::new();
/// let (mask, _) = silhouette.render(&cam, &positions, &grid.triangles());
/// assert_eq!(renderer.coverage(), mask);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
pub struct TexturedRenderer {
    params: TexturedParams,
    texture: DotTexture,
    light: Vec3,
    surface: SurfaceRaster,
    background: RgbImage,
    image: RgbImage,
}

impl TexturedRenderer {
    /// A renderer with `params`' texture; the first call sizes the buffers.
    pub fn new(params: TexturedParams) -> TexturedRenderer {
        let texture = DotTexture::new(&params.texture);
        // A zero or non-finite light would make every surface ambient; fall back to overhead.
        let light = params
            .light
            .try_normalize(Real::EPSILON)
            .unwrap_or(Vec3::y());
        TexturedRenderer {
            params,
            texture,
            light,
            surface: SurfaceRaster::new(),
            background: RgbImage::new(0, 0),
            image: RgbImage::new(0, 0),
        }
    }

    /// The settings it renders with.
    pub fn params(&self) -> &TexturedParams {
        &self.params
    }

    /// The print on the cloth.
    pub fn texture(&self) -> &DotTexture {
        &self.texture
    }

    /// Renders the mesh (`positions` and `triangles` as for the silhouette renderer, `uvs` its
    /// texture coordinates per vertex) as `camera` sees them. Triangles are skipped by the
    /// silhouette rasteriser's rules (a vertex behind the camera, an index out of range, zero
    /// area), and also when an index is out of range of `uvs`.
    pub fn render(
        &mut self,
        camera: &Camera,
        positions: &[Vec3],
        uvs: &[(Real, Real)],
        triangles: &[[u32; 3]],
    ) -> &RgbImage {
        self.restore_background(camera, positions);
        let eye = camera.centre();
        let (width, height) = (camera.width(), camera.height());
        for tri in triangles {
            let Some(corners) = self.surface.corners(positions, uvs, tri) else {
                continue;
            };
            let brightness = self.brightness(&corners, &eye);
            let Self {
                texture,
                image,
                surface,
                ..
            } = self;
            let pixels: &mut [u8] = image;
            surface.fill(&corners, width, height, |i, u, v| {
                let colour = texture.colour(u, v);
                for (out, c) in pixels[3 * i..3 * i + 3].iter_mut().zip(colour) {
                    *out = to_u8(c * brightness);
                }
            });
        }
        &self.image
    }

    /// The last rendered image.
    pub fn image(&self) -> &RgbImage {
        &self.image
    }

    /// The pixels the last call drew cloth into: the silhouette of the same mesh.
    pub fn coverage(&self) -> &BitMask {
        &self.surface.coverage
    }

    /// The box holding every cloth pixel of the last call.
    pub fn bbox(&self) -> PixelBox {
        self.surface.bbox
    }

    /// Sizes the buffers for `camera`, or restores the last call's box to background.
    fn restore_background(&mut self, camera: &Camera, positions: &[Vec3]) {
        let (width, height) = (camera.width(), camera.height());
        let b = self.surface.bbox;
        if self.surface.begin(camera, positions) {
            self.background = background(width, height, &self.params);
            self.image = self.background.clone();
            return;
        }
        let row = width as usize;
        for y in b.y0 as usize..b.y1 as usize {
            let (x0, x1) = (y * row + b.x0 as usize, y * row + b.x1 as usize);
            let (image, background): (&mut [u8], &[u8]) = (&mut self.image, &self.background);
            image[3 * x0..3 * x1].copy_from_slice(&background[3 * x0..3 * x1]);
        }
    }

    /// Two-sided Lambert: the normal is turned to face the camera, so the side in view is lit
    /// only when the light is on that side too.
    fn brightness(&self, corners: &[Corner; 3], eye: &Vec3) -> f32 {
        let [a, b, c] = corners.map(|k| k.world);
        let ambient = self.params.ambient.clamp(0.0, 1.0);
        // A triangle collapsed in space has no normal; show it as if it faced the light.
        let Some(mut normal) = (b - a).cross(&(c - a)).try_normalize(Real::EPSILON) else {
            return 1.0;
        };
        if normal.dot(&(eye - a)) < 0.0 {
            normal = -normal;
        }
        (ambient + (1.0 - ambient) * normal.dot(&self.light).max(0.0)) as f32
    }
}

#[inline]
fn to_u8(c: f32) -> u8 {
    // `as` saturates, and maps NaN to 0.
    (c * 255.0 + 0.5) as u8
}

/// The plain background with its faint noise, a fixed function of pixel and seed.
fn background(width: u32, height: u32, params: &TexturedParams) -> RgbImage {
    let amplitude = i32::from(params.background_noise);
    let seed = params.texture.seed;
    RgbImage::from_fn(width, height, |x, y| {
        let h = mix(seed ^ (u64::from(y) << 32 | u64::from(x)));
        // Grey noise (one offset for all channels), so the background stays colourless.
        let offset = if amplitude == 0 {
            0
        } else {
            (h % (2 * amplitude as u64 + 1)) as i32 - amplitude
        };
        image::Rgb(
            params
                .background
                .map(|c| (i32::from(c) + offset).clamp(0, 255) as u8),
        )
    })
}

/// SplitMix64's finaliser: a cheap, well-mixed hash of a pixel's coordinates.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ClothGrid, Pose};
    use crate::raster::dot_texture::BASE;
    use crate::raster::silhouette_renderer::tests::overhead_camera;
    use crate::raster::SilhouetteRenderer;

    struct Mesh {
        positions: Vec<Vec3>,
        uvs: Vec<(Real, Real)>,
        triangles: Vec<[u32; 3]>,
    }

    /// A cloth with a lifted corner and a fold over itself, so triangles overlap on screen.
    fn folded(n: usize, phase: Real) -> Mesh {
        let grid = ClothGrid::new(n, n, 0.8, 0.8);
        let mut positions = grid.flat_positions(&Pose {
            origin: [-0.4, 0.0, -0.4],
            yaw_deg: 8.0,
        });
        for (i, p) in positions.iter_mut().enumerate() {
            let (u, v) = grid.uv(i);
            // Fold the far half (u > 0.6) back over the near one, lifted a little.
            if u > 0.6 {
                let over = u - 0.6;
                p.x -= 2.0 * over * 0.8;
                p.y = 0.05 + 0.1 * over;
            }
            p.y += 0.04 * libm::sin(6.0 * v + phase).abs();
        }
        Mesh {
            uvs: grid.uvs(),
            triangles: grid.triangles(),
            positions,
        }
    }

    fn render(renderer: &mut TexturedRenderer, cam: &Camera, mesh: &Mesh) -> RgbImage {
        renderer
            .render(cam, &mesh.positions, &mesh.uvs, &mesh.triangles)
            .clone()
    }

    #[test]
    fn cloth_pixels_are_exactly_the_silhouette() {
        let mut cameras = vec![overhead_camera()];
        let synth = crate::synth::lift_corner(&Default::default()).expect("preset cameras");
        cameras.extend(synth.scene.cameras.iter().map(|c| c.camera.clone()));
        let mut renderer = TexturedRenderer::new(TexturedParams::default());
        let mut silhouette = SilhouetteRenderer::new();
        for cam in &cameras {
            for phase in [0.0, 0.7] {
                let mesh = folded(15, phase);
                // Move the cloth under the lift-corner cameras' target as well.
                let mesh = if cam == &cameras[0] {
                    mesh
                } else {
                    Mesh {
                        positions: mesh
                            .positions
                            .iter()
                            .map(|p| p + Vec3::new(0.5, 0.0, 0.5))
                            .collect(),
                        ..mesh
                    }
                };
                let image = render(&mut renderer, cam, &mesh);
                let (mask, bbox) = silhouette.render(cam, &mesh.positions, &mesh.triangles);
                assert!(mask.count_ones() > 1000, "cloth too small to test");
                assert_eq!(renderer.coverage(), mask);
                assert_eq!(renderer.bbox(), bbox);
                let background = background(cam.width(), cam.height(), renderer.params());
                let (mut drawn, mut differ) = (0u64, 0u64);
                for (x, y, px) in image.enumerate_pixels() {
                    if mask.get(x, y) {
                        // Every covered pixel got a surface (its depth was written).
                        let i = y as usize * cam.width() as usize + x as usize;
                        drawn += u64::from(renderer.surface.inverse_depth[i] > 0.0);
                        differ += u64::from(px != background.get_pixel(x, y));
                    } else {
                        assert_eq!(px, background.get_pixel(x, y), "({x}, {y}) outside");
                    }
                }
                assert_eq!(drawn, mask.count_ones());
                // A cloth pixel may match the grey by chance, but hardly ever.
                assert!(
                    differ * 100 >= mask.count_ones() * 99,
                    "{differ} of {} cloth pixels differ from the background",
                    mask.count_ones()
                );
            }
        }
    }

    #[test]
    fn rendering_is_deterministic_and_reuses_buffers_cleanly() {
        let cam = overhead_camera();
        let (a, b) = (folded(12, 0.0), folded(9, 1.3));
        let mut first = TexturedRenderer::new(TexturedParams::default());
        let image_a = render(&mut first, &cam, &a);
        let image_b = render(&mut first, &cam, &b);
        // After another mesh, only its box is restored: the result must match a fresh renderer.
        let again = render(&mut first, &cam, &a);
        let fresh = render(
            &mut TexturedRenderer::new(TexturedParams::default()),
            &cam,
            &a,
        );
        assert_eq!(image_a, again);
        assert_eq!(image_a, fresh);
        assert_ne!(image_a, image_b);
    }

    #[test]
    fn the_seed_picks_the_print() {
        let cam = overhead_camera();
        let mesh = folded(12, 0.0);
        let with_seed = |seed| {
            let params = TexturedParams {
                texture: DotTextureParams {
                    seed,
                    ..Default::default()
                },
                ..Default::default()
            };
            render(&mut TexturedRenderer::new(params), &cam, &mesh)
        };
        assert_eq!(with_seed(3), with_seed(3));
        assert_ne!(with_seed(3), with_seed(4));
    }

    /// A square of 3 × 3 particles, `side` m wide, centred at `centre`, tilted by `tilt_deg`
    /// about the world x axis.
    fn square(centre: Vec3, side: Real, tilt_deg: Real) -> Mesh {
        let grid = ClothGrid::new(3, 3, side, side);
        let (s, c) = libm::sincos(tilt_deg.to_radians());
        let positions = grid
            .flat_positions(&Pose::default())
            .iter()
            .map(|p| {
                let (x, z) = (p.x - side / 2.0, p.z - side / 2.0);
                centre + Vec3::new(x, z * s, z * c)
            })
            .collect();
        Mesh {
            uvs: grid.uvs(),
            triangles: grid.triangles(),
            positions,
        }
    }

    /// The cloth colours of `image` where `mask` is set.
    fn cloth_colours(image: &RgbImage, mask: &BitMask) -> Vec<[u8; 3]> {
        image
            .enumerate_pixels()
            .filter(|(x, y, _)| mask.get(*x, *y))
            .map(|(_, _, p)| p.0)
            .collect()
    }

    #[test]
    fn a_surface_turned_from_the_light_is_darker() {
        // A plain print (no dots) under an overhead light: every cloth pixel is the base colour
        // times the surface's brightness.
        let params = TexturedParams {
            texture: DotTextureParams {
                dots: 0,
                ..Default::default()
            },
            light: Vec3::y(),
            ambient: 0.3,
            ..Default::default()
        };
        let cam = overhead_camera();
        let mut renderer = TexturedRenderer::new(params);
        let mut shade = |tilt: Real| {
            let mesh = square(Vec3::new(0.0, 0.0, 0.0), 0.4, tilt);
            let image = render(&mut renderer, &cam, &mesh);
            let colours = cloth_colours(&image, renderer.coverage());
            assert!(colours.len() > 500, "tilt {tilt}: {} px", colours.len());
            assert!(
                colours.iter().all(|c| c == &colours[0]),
                "tilt {tilt}: uneven"
            );
            colours[0]
        };
        let expected = |brightness: f32| BASE.map(|c| to_u8(c * brightness));
        let flat = shade(0.0);
        let tilted = shade(60.0);
        // Within one 8-bit level: the brightness is rounded to f32 on the way.
        let close = |a: [u8; 3], b: [u8; 3]| (0..3).all(|k| a[k].abs_diff(b[k]) <= 1);
        assert!(close(flat, expected(1.0)), "{flat:?}");
        // cos 60° = 0.5: 0.3 + 0.7 · 0.5.
        assert!(close(tilted, expected(0.65)), "{tilted:?}");
        assert!(
            (0..3).all(|k| tilted[k] < flat[k]),
            "{tilted:?} vs {flat:?}"
        );
        // Seen from below, a surface lit from above gets only the ambient light.
        let below = Camera::look_at(
            *cam.k(),
            [0.0; 5],
            &Vec3::new(0.0, -2.0, 0.1),
            &Vec3::zeros(),
            &Vec3::y(),
            cam.width(),
            cam.height(),
        )
        .expect("valid camera");
        let mesh = square(Vec3::zeros(), 0.4, 0.0);
        let image = render(&mut renderer, &below, &mesh);
        let colours = cloth_colours(&image, renderer.coverage());
        assert!(!colours.is_empty());
        assert!(
            colours.iter().all(|c| close(*c, expected(0.3))),
            "{:?}",
            colours[0]
        );
    }

    #[test]
    fn the_nearer_surface_hides_the_farther_in_either_order() {
        let cam = overhead_camera();
        let near = square(Vec3::new(0.0, 0.3, 0.0), 0.3, 0.0);
        let far = square(Vec3::new(0.05, 0.0, 0.05), 0.5, 0.0);
        // One mesh holding both squares, in either order; the near square's uvs are shifted
        // by half a tile so that its print differs from the far one's beneath it.
        let join = |first: &Mesh, second: &Mesh| {
            let offset = first.positions.len() as u32;
            Mesh {
                positions: [first.positions.clone(), second.positions.clone()].concat(),
                uvs: [first.uvs.clone(), second.uvs.clone()].concat(),
                triangles: first
                    .triangles
                    .iter()
                    .copied()
                    .chain(second.triangles.iter().map(|t| t.map(|i| i + offset)))
                    .collect(),
            }
        };
        let near = Mesh {
            uvs: near
                .uvs
                .iter()
                .map(|(u, v)| (u + 0.125, v + 0.125))
                .collect(),
            ..near
        };
        let mut renderer = TexturedRenderer::new(TexturedParams::default());
        let alone = render(&mut renderer, &cam, &near);
        let near_mask = renderer.coverage().clone();
        let near_first = render(&mut renderer, &cam, &join(&near, &far));
        let far_first = render(&mut renderer, &cam, &join(&far, &near));
        assert_eq!(near_first, far_first);
        let far_alone = render(&mut renderer, &cam, &far);
        let mut hidden = 0;
        for (x, y, px) in alone.enumerate_pixels() {
            if near_mask.get(x, y) {
                assert_eq!(near_first.get_pixel(x, y), px, "({x}, {y})");
                hidden += u64::from(far_alone.get_pixel(x, y) != px);
            }
        }
        // The test means something only if the far square would have shown differently there
        // (where both show the plain base between dots, they agree).
        assert!(
            hidden * 5 > near_mask.count_ones(),
            "only {hidden} of {} px differ",
            near_mask.count_ones()
        );
    }
}
