/// An axis-aligned pixel rectangle, inclusive–exclusive: columns `x0..x1`, rows `y0..y1`.
///
/// Raster and XOR work stays inside such boxes so that its cost follows the silhouette's size,
/// not the image's. Every empty box compares equal to [`PixelBox::EMPTY`] after normalisation by
/// [`PixelBox::union`] or [`PixelBox::clamp_to`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PixelBox {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// One past the last column.
    pub x1: u32,
    /// One past the last row.
    pub y1: u32,
}

impl Default for PixelBox {
    fn default() -> Self {
        PixelBox::EMPTY
    }
}

impl PixelBox {
    /// The canonical empty box.
    pub const EMPTY: PixelBox = PixelBox {
        x0: 0,
        y0: 0,
        x1: 0,
        y1: 0,
    };

    /// Columns `x0..x1`, rows `y0..y1`; empty when either range is.
    pub fn new(x0: u32, y0: u32, x1: u32, y1: u32) -> PixelBox {
        PixelBox { x0, y0, x1, y1 }
    }

    /// The whole `width × height` image.
    pub fn full(width: u32, height: u32) -> PixelBox {
        PixelBox::new(0, 0, width, height)
    }

    /// True when the box holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.x0 >= self.x1 || self.y0 >= self.y1
    }

    /// Width in pixels (0 when empty).
    pub fn width(&self) -> u32 {
        if self.is_empty() {
            0
        } else {
            self.x1 - self.x0
        }
    }

    /// Height in pixels (0 when empty).
    pub fn height(&self) -> u32 {
        if self.is_empty() {
            0
        } else {
            self.y1 - self.y0
        }
    }

    /// Number of pixels.
    pub fn area(&self) -> u64 {
        self.width() as u64 * self.height() as u64
    }

    /// Whether pixel (x, y) lies inside.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        (self.x0..self.x1).contains(&x) && (self.y0..self.y1).contains(&y)
    }

    /// The smallest box holding both; an empty operand is ignored.
    pub fn union(&self, other: &PixelBox) -> PixelBox {
        match (self.is_empty(), other.is_empty()) {
            (true, true) => PixelBox::EMPTY,
            (true, false) => *other,
            (false, true) => *self,
            (false, false) => PixelBox {
                x0: self.x0.min(other.x0),
                y0: self.y0.min(other.y0),
                x1: self.x1.max(other.x1),
                y1: self.y1.max(other.y1),
            },
        }
    }

    /// Grows the box to hold pixel (x, y).
    pub fn include(&mut self, x: u32, y: u32) {
        let pixel = PixelBox::new(x, y, x.saturating_add(1), y.saturating_add(1));
        *self = self.union(&pixel);
    }

    /// The part inside a `width × height` image.
    pub fn clamp_to(&self, width: u32, height: u32) -> PixelBox {
        let b = PixelBox {
            x0: self.x0.min(width),
            y0: self.y0.min(height),
            x1: self.x1.min(width),
            y1: self.y1.min(height),
        };
        if b.is_empty() {
            PixelBox::EMPTY
        } else {
            b
        }
    }

    /// Indices of the `u64` row words that the box's columns touch.
    pub fn word_range(&self) -> std::ops::Range<usize> {
        if self.is_empty() {
            0..0
        } else {
            self.x0 as usize / 64..(self.x1 as usize).div_ceil(64)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_boxes_are_ignored_by_union() {
        let a = PixelBox::new(3, 4, 10, 12);
        let weird_empty = PixelBox::new(50, 50, 20, 60);
        assert!(weird_empty.is_empty());
        assert_eq!(a.union(&weird_empty), a);
        assert_eq!(weird_empty.union(&a), a);
        assert_eq!(weird_empty.union(&PixelBox::EMPTY), PixelBox::EMPTY);
        assert_eq!(weird_empty.area(), 0);
    }

    #[test]
    fn union_covers_both() {
        let u = PixelBox::new(3, 4, 10, 12).union(&PixelBox::new(8, 1, 20, 5));
        assert_eq!(u, PixelBox::new(3, 1, 20, 12));
        assert_eq!((u.width(), u.height(), u.area()), (17, 11, 187));
    }

    #[test]
    fn include_grows_from_empty() {
        let mut b = PixelBox::EMPTY;
        b.include(5, 7);
        assert_eq!(b, PixelBox::new(5, 7, 6, 8));
        b.include(2, 9);
        assert_eq!(b, PixelBox::new(2, 7, 6, 10));
        assert!(b.contains(2, 9) && !b.contains(6, 9));
    }

    #[test]
    fn clamp_cuts_to_the_image() {
        assert_eq!(
            PixelBox::new(5, 5, 100, 100).clamp_to(64, 48),
            PixelBox::new(5, 5, 64, 48)
        );
        assert_eq!(
            PixelBox::new(70, 5, 100, 100).clamp_to(64, 48),
            PixelBox::EMPTY
        );
    }

    #[test]
    fn word_range_rounds_outwards() {
        assert_eq!(PixelBox::new(63, 0, 65, 1).word_range(), 0..2);
        assert_eq!(PixelBox::new(64, 0, 128, 1).word_range(), 1..2);
        assert_eq!(PixelBox::EMPTY.word_range(), 0..0);
    }
}
