use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::math::Real;

/// Settings of a [`DotTexture`]. Plain data with defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct DotTextureParams {
    /// Picks the dots; the same seed always gives the same texture. Default 1.
    pub seed: u64,
    /// Tiles along each of u and v across the cloth's [0, 1]² texture square. Default 4 (a 4 × 4
    /// print). More repeats make the pattern smaller and a tracker's matches more ambiguous.
    pub repeats: u32,
    /// Dots per tile. Default 28. More dots leave less of the plain base colour between them.
    pub dots: usize,
    /// Dot radius range as a fraction of the tile's side. Default 0.02 to 0.075.
    pub radius: (Real, Real),
    /// Texels along each side of one tile (at least 4). Default 128: about one texel per pixel
    /// for a 1 m cloth filling half of a 640 × 480 view, so sampling neither blurs nor aliases.
    pub tile_texels: usize,
}

impl Default for DotTextureParams {
    fn default() -> Self {
        DotTextureParams {
            seed: 1,
            repeats: 4,
            dots: 28,
            radius: (0.02, 0.075),
            tile_texels: 128,
        }
    }
}

/// A procedural print: one square tile of random coloured dots on a light base, repeated
/// `repeats × repeats` times over the cloth's (u, v) square.
///
/// The tile wraps around (dots crossing its border continue on the opposite side), so the
/// repeats join without seams, and `colour(u, v)` depends only on `(u, v)` modulo the tile.
#[derive(Clone, Debug, PartialEq)]
pub struct DotTexture {
    repeats: Real,
    size: usize,
    /// Linear RGB in [0, 1], row-major, `size × size`.
    texels: Vec<[f32; 3]>,
}

/// The tile's base colour, between the dots: an off-white, like printed cotton.
pub(super) const BASE: [f32; 3] = [0.92, 0.9, 0.84];

impl DotTexture {
    /// Generates the tile from `params.seed`.
    pub fn new(params: &DotTextureParams) -> DotTexture {
        let size = params.tile_texels.max(4);
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        let (r_lo, r_hi) = (
            params.radius.0.min(params.radius.1),
            params.radius.0.max(params.radius.1),
        );
        let dots: Vec<Dot> = (0..params.dots)
            .map(|_| Dot {
                centre: (rng.gen::<Real>(), rng.gen::<Real>()),
                radius: if r_hi > r_lo {
                    rng.gen_range(r_lo..r_hi)
                } else {
                    r_lo
                },
                colour: saturated_colour(&mut rng),
            })
            .collect();
        let texel = 1.0 / size as Real;
        let mut texels = vec![BASE; size * size];
        for (k, out) in texels.iter_mut().enumerate() {
            let p = (
                ((k % size) as Real + 0.5) * texel,
                ((k / size) as Real + 0.5) * texel,
            );
            // Later dots paint over earlier ones; a one-texel ramp at each rim keeps edges from
            // stair-stepping, which would give trackers corners that the cloth does not have.
            for dot in &dots {
                let d = wrapped_distance(p, dot.centre);
                let cover = ((dot.radius - d) / texel + 0.5).clamp(0.0, 1.0) as f32;
                if cover > 0.0 {
                    for (o, d) in out.iter_mut().zip(dot.colour) {
                        *o += (d - *o) * cover;
                    }
                }
            }
        }
        DotTexture {
            repeats: params.repeats.max(1) as Real,
            size,
            texels,
        }
    }

    /// Tiles along each of u and v.
    pub fn repeats(&self) -> u32 {
        self.repeats as u32
    }

    /// The colour (linear RGB in [0, 1]) at cloth coordinates `(u, v)`, bilinearly filtered
    /// between texel centres, wrapping around the tile.
    pub fn colour(&self, u: Real, v: Real) -> [f32; 3] {
        let n = self.size as Real;
        let (s, t) = (u * self.repeats * n - 0.5, v * self.repeats * n - 0.5);
        if !(s.is_finite() && t.is_finite()) {
            return BASE;
        }
        let (s0, t0) = (s.floor(), t.floor());
        let (fs, ft) = ((s - s0) as f32, (t - t0) as f32);
        let wrap = |i: Real| (i as i64).rem_euclid(self.size as i64) as usize;
        let (x0, y0) = (wrap(s0), wrap(t0));
        let (x1, y1) = ((x0 + 1) % self.size, (y0 + 1) % self.size);
        let at = |x: usize, y: usize| self.texels[y * self.size + x];
        let (a, b, c, d) = (at(x0, y0), at(x1, y0), at(x0, y1), at(x1, y1));
        let mut out = [0.0; 3];
        for k in 0..3 {
            let top = a[k] + (b[k] - a[k]) * fs;
            let bottom = c[k] + (d[k] - c[k]) * fs;
            out[k] = top + (bottom - top) * ft;
        }
        out
    }
}

struct Dot {
    centre: (Real, Real),
    radius: Real,
    colour: [f32; 3],
}

/// Distance on the unit torus, so that dots wrap across the tile's borders.
fn wrapped_distance(p: (Real, Real), q: (Real, Real)) -> Real {
    let d = |a: Real, b: Real| {
        let d = (a - b).abs();
        d.min(1.0 - d)
    };
    libm::hypot(d(p.0, q.0), d(p.1, q.1))
}

/// A random strong colour: a random hue at high saturation and a random value, so that dots
/// stand out from the base and from each other, yet many share a hue (as prints do).
fn saturated_colour(rng: &mut ChaCha8Rng) -> [f32; 3] {
    let hue: f32 = rng.gen_range(0.0..6.0);
    let saturation: f32 = rng.gen_range(0.6..1.0);
    let value: f32 = rng.gen_range(0.35..0.95);
    let f = hue.fract();
    let (p, q, t) = (
        value * (1.0 - saturation),
        value * (1.0 - saturation * f),
        value * (1.0 - saturation * (1.0 - f)),
    );
    match hue as u32 {
        0 => [value, t, p],
        1 => [q, value, p],
        2 => [p, value, t],
        3 => [p, q, value],
        4 => [t, p, value],
        _ => [value, p, q],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_uv_modulo_the_tile_gives_the_same_colour() {
        let texture = DotTexture::new(&DotTextureParams::default());
        let tile = 1.0 / texture.repeats() as Real;
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for _ in 0..500 {
            // Multiples of 2^-12 keep `u + k·tile` exact, so any difference is the texture's.
            let u = rng.gen_range(0..1024) as Real / 4096.0;
            let v = rng.gen_range(0..1024) as Real / 4096.0;
            let (i, j) = (rng.gen_range(0..4), rng.gen_range(0..4));
            let shifted = texture.colour(u + i as Real * tile, v + j as Real * tile);
            assert_eq!(
                texture.colour(u, v),
                shifted,
                "uv ({u}, {v}) tile ({i}, {j})"
            );
        }
    }

    #[test]
    fn the_tile_is_not_uniform() {
        // A repetitive pattern must still have structure inside a tile, or there is nothing
        // to track: several distinct colours, and some pixels far from the base.
        let texture = DotTexture::new(&DotTextureParams::default());
        let samples: Vec<[f32; 3]> = (0..64)
            .flat_map(|j| (0..64).map(move |i| (i as Real / 256.0, j as Real / 256.0)))
            .map(|(u, v)| texture.colour(u, v))
            .collect();
        let far = samples
            .iter()
            .filter(|c| (0..3).map(|k| (c[k] - BASE[k]).abs()).sum::<f32>() > 0.5)
            .count();
        assert!(
            far > samples.len() / 10,
            "only {far} of {} samples are dots",
            samples.len()
        );
        assert!(
            far < samples.len() * 9 / 10,
            "dots cover {far} of {} samples: no base left",
            samples.len()
        );
    }

    #[test]
    fn seeds_repeat_exactly_and_differ_from_each_other() {
        let with_seed = |seed| {
            DotTexture::new(&DotTextureParams {
                seed,
                ..Default::default()
            })
        };
        assert_eq!(with_seed(5), with_seed(5));
        assert_ne!(with_seed(5), with_seed(6));
    }

    #[test]
    fn colours_stay_in_range() {
        let texture = DotTexture::new(&DotTextureParams::default());
        for (u, v) in [(0.0, 0.0), (1.0, 1.0), (-0.3, 2.7), (0.999, 0.001)] {
            let c = texture.colour(u, v);
            assert!(
                c.iter().all(|x| (0.0..=1.0).contains(x)),
                "{c:?} at ({u}, {v})"
            );
        }
        assert_eq!(texture.colour(Real::NAN, 0.5), BASE);
    }
}
