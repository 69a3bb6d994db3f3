use super::PixelBox;

/// A bit-packed binary image: one bit per pixel, rows of `u64` words, bit `x % 64` of word
/// `x / 64` is pixel x. Bits past the width in a row's last word are always zero.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BitMask {
    width: u32,
    height: u32,
    words_per_row: usize,
    words: Vec<u64>,
}

impl BitMask {
    /// An all-zero mask.
    pub fn new(width: u32, height: u32) -> BitMask {
        let words_per_row = (width as usize).div_ceil(64);
        BitMask {
            width,
            height,
            words_per_row,
            words: vec![0; words_per_row * height as usize],
        }
    }

    /// A mask whose pixel (x, y) is `f(x, y)`.
    pub fn from_fn(width: u32, height: u32, mut f: impl FnMut(u32, u32) -> bool) -> BitMask {
        let mut m = BitMask::new(width, height);
        for y in 0..height {
            for x in 0..width {
                if f(x, y) {
                    m.set(x, y, true);
                }
            }
        }
        m
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Words per row.
    pub fn words_per_row(&self) -> usize {
        self.words_per_row
    }

    /// Every row's words, row after row.
    #[inline]
    pub fn words(&self) -> &[u64] {
        &self.words
    }

    /// One row's words.
    #[inline]
    pub fn row(&self, y: u32) -> &[u64] {
        let start = y as usize * self.words_per_row;
        &self.words[start..start + self.words_per_row]
    }

    /// One row's words, mutable. Callers keep the bits past the width zero.
    #[inline]
    pub fn row_mut(&mut self, y: u32) -> &mut [u64] {
        let start = y as usize * self.words_per_row;
        &mut self.words[start..start + self.words_per_row]
    }

    /// Pixel (x, y); false outside the image.
    pub fn get(&self, x: u32, y: u32) -> bool {
        if x >= self.width || y >= self.height {
            return false;
        }
        self.row(y)[x as usize / 64] >> (x % 64) & 1 == 1
    }

    /// Sets pixel (x, y); ignored outside the image.
    pub fn set(&mut self, x: u32, y: u32, value: bool) {
        if x >= self.width || y >= self.height {
            return;
        }
        let word = &mut self.row_mut(y)[x as usize / 64];
        let bit = 1u64 << (x % 64);
        if value {
            *word |= bit;
        } else {
            *word &= !bit;
        }
    }

    /// Number of set pixels.
    pub fn count_ones(&self) -> u64 {
        self.words.iter().map(|w| w.count_ones() as u64).sum()
    }

    /// Clears every pixel.
    pub fn clear(&mut self) {
        self.words.fill(0);
    }

    /// Sets pixels `x0..x1` of row `y`, whole words at a time; the span is clipped to the image.
    #[inline(always)]
    pub fn set_span(&mut self, y: u32, x0: u32, x1: u32) {
        let x1 = x1.min(self.width);
        if y >= self.height || x0 >= x1 {
            return;
        }
        let row = self.row_mut(y);
        let (w0, w1) = (x0 as usize / 64, (x1 - 1) as usize / 64);
        let (head, tail) = (!0u64 << (x0 % 64), !0u64 >> (63 - (x1 - 1) % 64));
        // Short spans land in one word or two about equally often in a mesh; choosing the masks
        // with selects instead of branching avoids a mispredicted branch per span. When w0 == w1
        // both writes hit the same word with the same bits.
        let single = w0 == w1;
        row[w0] |= head & if single { tail } else { !0 };
        row[w1] |= tail & if single { head } else { !0 };
        if w1 > w0 + 1 {
            row[w0 + 1..w1].fill(!0);
        }
    }

    /// Clears the pixels inside `b` (clipped to the image); the rest stays as it was.
    pub fn clear_box(&mut self, b: &PixelBox) {
        let b = b.clamp_to(self.width, self.height);
        if b.is_empty() {
            return;
        }
        let (w0, w1) = (b.x0 as usize / 64, (b.x1 - 1) as usize / 64);
        let (head, tail) = (!0u64 << (b.x0 % 64), !0u64 >> (63 - (b.x1 - 1) % 64));
        for y in b.y0..b.y1 {
            let row = self.row_mut(y);
            if w0 == w1 {
                row[w0] &= !(head & tail);
            } else {
                row[w0] &= !head;
                row[w0 + 1..w1].fill(0);
                row[w1] &= !tail;
            }
        }
    }

    /// The smallest box holding every set pixel; [`PixelBox::EMPTY`] for an empty mask.
    pub fn bounding_box(&self) -> PixelBox {
        let mut b = PixelBox::EMPTY;
        for y in 0..self.height {
            let row = self.row(y);
            let Some(first) = row.iter().position(|&w| w != 0) else {
                continue;
            };
            // `first` exists, so a last non-zero word does too.
            let last = row.iter().rposition(|&w| w != 0).unwrap_or(first);
            let x0 = first as u32 * 64 + row[first].trailing_zeros();
            let x1 = last as u32 * 64 + 64 - row[last].leading_zeros();
            b = b.union(&PixelBox::new(x0, y, x1, y + 1));
        }
        b
    }

    /// The mask as text, one line per row, `#` for a set pixel and `.` for a clear one.
    pub fn to_ascii(&self) -> String {
        let mut s = String::with_capacity((self.width as usize + 1) * self.height as usize);
        for y in 0..self.height {
            s.extend((0..self.width).map(|x| if self.get(x, y) { '#' } else { '.' }));
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spans_set_exactly_their_pixels_across_word_boundaries() {
        for (x0, x1) in [
            (0, 1),
            (3, 64),
            (63, 65),
            (0, 130),
            (64, 128),
            (70, 200),
            (5, 5),
        ] {
            let mut m = BitMask::new(130, 2);
            m.set_span(1, x0, x1);
            let want = BitMask::from_fn(130, 2, |x, y| y == 1 && x >= x0 && x < x1.min(130));
            assert_eq!(m, want, "span {x0}..{x1}");
        }
    }

    #[test]
    fn clear_box_clears_only_the_box() {
        let mut m = BitMask::from_fn(150, 5, |_, _| true);
        m.clear_box(&PixelBox::new(10, 1, 140, 3));
        let want = BitMask::from_fn(150, 5, |x, y| {
            !(10..140).contains(&x) || !(1..3).contains(&y)
        });
        assert_eq!(m, want);
    }

    #[test]
    fn bounding_box_is_tight() {
        let m = BitMask::from_fn(200, 10, |x, y| (x == 63 && y == 2) || (x == 130 && y == 7));
        assert_eq!(m.bounding_box(), PixelBox::new(63, 2, 131, 8));
        assert_eq!(BitMask::new(20, 20).bounding_box(), PixelBox::EMPTY);
    }

    #[test]
    fn ascii_art_rows() {
        let m = BitMask::from_fn(3, 2, |x, y| x == y);
        assert_eq!(m.to_ascii(), "#..\n.#.\n");
    }
}
