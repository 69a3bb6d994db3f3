use super::{BitMask, PixelBox, RasterError};
use crate::math::Real;

/// Pixel counts comparing a simulated silhouette with an observed one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MaskScore {
    /// Pixels set in exactly one of the masks.
    pub xor: u64,
    /// Pixels set in both.
    pub intersection: u64,
    /// Pixels set in either.
    pub union: u64,
}

impl MaskScore {
    /// Compares `a` and `b` over the whole `u64` words that `region` touches, which is exact for
    /// the full images when `region` holds every set pixel of both (the union of their bounding
    /// boxes, say): words outside it are zero in both.
    pub fn within(a: &BitMask, b: &BitMask, region: &PixelBox) -> Result<MaskScore, RasterError> {
        if (a.width(), a.height()) != (b.width(), b.height()) {
            return Err(RasterError::SizeMismatch {
                observed: (b.width(), b.height()),
                simulated: (a.width(), a.height()),
            });
        }
        let region = region.clamp_to(a.width(), a.height());
        let words = region.word_range();
        let (mut xor, mut intersection) = (0u64, 0u64);
        for y in region.y0..region.y1 {
            let (ra, rb) = (&a.row(y)[words.clone()], &b.row(y)[words.clone()]);
            for (&wa, &wb) in ra.iter().zip(rb) {
                xor += (wa ^ wb).count_ones() as u64;
                intersection += (wa & wb).count_ones() as u64;
            }
        }
        // Every pixel of the union is in exactly one of the two, so no third popcount is needed.
        Ok(MaskScore {
            xor,
            intersection,
            union: xor + intersection,
        })
    }

    /// XOR per observed pixel: 0 for a perfect match, 1 for a disjoint silhouette of the same
    /// size. An empty observation (`observed_area == 0`, the cloth out of this camera's view)
    /// divides by 1 instead, so every simulated pixel counts as one error and the value stays
    /// finite for the optimiser.
    pub fn normalised_xor(&self, observed_area: u64) -> Real {
        self.xor as Real / observed_area.max(1) as Real
    }

    /// Intersection over union; 1 when both masks are empty (they agree perfectly).
    pub fn iou(&self) -> Real {
        if self.union == 0 {
            1.0
        } else {
            self.intersection as Real / self.union as Real
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raster::ObservedMask;
    use proptest::prelude::*;

    /// A mask whose set pixels all lie in `b`, each set with probability about ½ by a hash of `seed`.
    fn random_mask(width: u32, height: u32, b: PixelBox, seed: u64) -> BitMask {
        BitMask::from_fn(width, height, |x, y| {
            let mut h = seed ^ ((x as u64) << 32 | y as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            h ^= h >> 31;
            h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
            h ^= h >> 29;
            b.contains(x, y) && h & 1 == 1
        })
    }

    fn brute_force(a: &BitMask, b: &BitMask) -> MaskScore {
        let mut s = MaskScore::default();
        for y in 0..a.height() {
            for x in 0..a.width() {
                let (p, q) = (a.get(x, y), b.get(x, y));
                s.xor += (p != q) as u64;
                s.intersection += (p && q) as u64;
                s.union += (p || q) as u64;
            }
        }
        s
    }

    fn pixel_box(width: u32, height: u32) -> impl Strategy<Value = PixelBox> {
        (0..=width, 0..=width, 0..=height, 0..=height).prop_map(|(xa, xb, ya, yb)| {
            PixelBox::new(xa.min(xb), ya.min(yb), xa.max(xb), ya.max(yb))
        })
    }

    proptest! {
        #[test]
        fn counting_within_the_boxes_equals_the_full_image(
            (width, height) in (1u32..200, 1u32..40),
            seeds in (any::<u64>(), any::<u64>()),
            boxes in (pixel_box(200, 40), pixel_box(200, 40)),
        ) {
            let (sim_box, obs_box) = (boxes.0.clamp_to(width, height), boxes.1.clamp_to(width, height));
            let sim = random_mask(width, height, sim_box, seeds.0);
            let obs = ObservedMask::new(random_mask(width, height, obs_box, seeds.1));
            let got = obs.score(&sim, &sim_box).expect("same size");
            prop_assert_eq!(got, brute_force(&sim, obs.mask()));
            // The tight box works as well as the generating one.
            prop_assert_eq!(obs.score(&sim, &sim.bounding_box()).expect("same size"), got);
        }
    }

    #[test]
    fn a_mask_against_itself_is_perfect() {
        let m = random_mask(150, 30, PixelBox::new(10, 3, 140, 25), 7);
        let obs = ObservedMask::new(m.clone());
        let s = obs.score(&m, &m.bounding_box()).expect("same size");
        assert_eq!(s.xor, 0);
        assert_eq!(s.intersection, obs.area());
        assert_eq!(s.union, obs.area());
        assert_eq!(s.iou(), 1.0);
        assert_eq!(s.normalised_xor(obs.area()), 0.0);
    }

    #[test]
    fn disjoint_masks_score_one_and_zero() {
        let a = BitMask::from_fn(100, 10, |x, _| x < 30);
        let b = ObservedMask::new(BitMask::from_fn(100, 10, |x, _| x >= 70));
        let s = b.score(&a, &a.bounding_box()).expect("same size");
        assert_eq!((s.xor, s.intersection, s.union), (600, 0, 600));
        assert_eq!(s.iou(), 0.0);
        assert_eq!(s.normalised_xor(b.area()), 2.0);
    }

    #[test]
    fn empty_cases_stay_finite() {
        let empty = ObservedMask::new(BitMask::new(64, 8));
        let s = empty
            .score(&BitMask::new(64, 8), &PixelBox::EMPTY)
            .expect("same size");
        assert_eq!(
            (s.xor, s.iou(), s.normalised_xor(empty.area())),
            (0, 1.0, 0.0)
        );
        let some = BitMask::from_fn(64, 8, |x, y| x < 5 && y < 2);
        let s = empty.score(&some, &some.bounding_box()).expect("same size");
        assert_eq!(s.normalised_xor(empty.area()), 10.0);
    }

    #[test]
    fn different_sizes_are_an_error() {
        let obs = ObservedMask::new(BitMask::new(64, 8));
        let err = obs
            .score(&BitMask::new(64, 9), &PixelBox::EMPTY)
            .unwrap_err();
        assert_eq!(
            err,
            RasterError::SizeMismatch {
                observed: (64, 8),
                simulated: (64, 9)
            }
        );
    }
}
