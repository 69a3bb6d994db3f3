//! Scanline rasterisation of 2-D triangles into a [`BitMask`].
//!
//! Coverage rule: pixel (x, y) is covered when its centre (x + 0.5, y + 0.5) lies inside a
//! triangle or on its boundary. The test is inclusive so that triangles sharing an edge never
//! leave a hole between them: both compute the edge's crossing of a row from the same two
//! endpoints in the same order, so they agree on it to the last bit. A silhouette is a union, so
//! the double coverage of shared edges and of overlapping folds costs nothing.

use super::{BitMask, PixelBox};
use crate::math::{Point2, Real};

/// Largest accepted vertex coordinate magnitude, pixels. Beyond it a triangle is skipped: only a
/// vertex within nanometres of the camera plane projects that far, and such a triangle crosses the
/// plane, where its projection is no longer the triangle spanned by the projected corners. Below it
/// every product in the edge set-up is finite.
pub const MAX_COORDINATE: Real = 1e15;

/// Rasterises every triangle of `triangles` (vertex indices into `points`) into `mask` and
/// returns the box of pixels it set (already clipped to the image).
///
/// `points` may be plain [`Point2`]s or `Option<Point2>` as produced by
/// [`Camera::project_all`](crate::camera::Camera::project_all). A triangle is skipped when a
/// vertex is `None` (behind the camera), not finite or beyond [`MAX_COORDINATE`], when an index is
/// out of range, or when it is degenerate (zero area). Either winding is accepted. Pixels already
/// set in `mask` stay set.
pub fn rasterize_triangles<P>(points: &[P], triangles: &[[u32; 3]], mask: &mut BitMask) -> PixelBox
where
    P: Copy + Into<Option<Point2>>,
{
    let vertex = |i: u32| points.get(i as usize).and_then(|&p| p.into());
    let mut touched = PixelBox::EMPTY;
    for &[i, j, k] in triangles {
        if let (Some(a), Some(b), Some(c)) = (vertex(i), vertex(j), vertex(k)) {
            touched = touched.union(&rasterize_triangle(a, b, c, mask));
        }
    }
    touched
}

/// Rasterises one triangle into `mask` (see [`rasterize_triangles`] for the rules) and returns the
/// box of pixels it set.
pub fn rasterize_triangle(a: Point2, b: Point2, c: Point2, mask: &mut BitMask) -> PixelBox {
    let (width, height) = (mask.width(), mask.height());
    if width == 0 || height == 0 || ![a, b, c].iter().all(in_range) {
        return PixelBox::EMPTY;
    }
    let area2 = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if area2 == 0.0 {
        return PixelBox::EMPTY;
    }
    let y_min = a.y.min(b.y).min(c.y);
    let y_max = a.y.max(b.y).max(c.y);
    // Rows whose centre lies in [y_min, y_max], clipped to the image. The clamps happen in floating
    // point, before any conversion, so off-image coordinates cannot wrap.
    let row_first = (y_min - 0.5).ceil().max(0.0);
    let row_last = (y_max - 0.5).floor().min((height - 1) as Real);
    if row_first > row_last {
        return PixelBox::EMPTY;
    }
    let edges = [Edge::new(a, b), Edge::new(b, c), Edge::new(c, a)];
    let last_column = (width - 1) as Real;
    let (mut x0, mut x1, mut y0, mut y1) = (u32::MAX, 0u32, u32::MAX, 0u32);
    for y in row_first as u32..=row_last as u32 {
        let centre = y as Real + 0.5;
        let (mut lo, mut hi) = (Real::INFINITY, Real::NEG_INFINITY);
        for e in &edges {
            if let Some((l, h)) = e.crossing(centre) {
                lo = lo.min(l);
                hi = hi.max(h);
            }
        }
        // Columns whose centre lies in [lo, hi], clipped to the image.
        let first = (lo - 0.5).ceil().max(0.0);
        let last = (hi - 0.5).floor().min(last_column);
        if first > last {
            continue;
        }
        let (first, last) = (first as u32, last as u32);
        mask.set_span(y, first, last + 1);
        x0 = x0.min(first);
        x1 = x1.max(last + 1);
        y0 = y0.min(y);
        y1 = y + 1;
    }
    if y0 == u32::MAX {
        PixelBox::EMPTY
    } else {
        PixelBox::new(x0, y0, x1, y1)
    }
}

fn in_range(p: &Point2) -> bool {
    // NaN fails both comparisons.
    p.x.abs() <= MAX_COORDINATE && p.y.abs() <= MAX_COORDINATE
}

/// A triangle edge with its endpoints in a canonical order (lower y first), so that the two
/// triangles sharing it compute bit-identical row crossings whatever their vertex order.
struct Edge {
    x_top: Real,
    y_top: Real,
    y_bottom: Real,
    dx: Real,
    dy: Real,
    x_min: Real,
    x_max: Real,
}

impl Edge {
    fn new(p: Point2, q: Point2) -> Edge {
        let (top, bottom) = if (p.y, p.x) <= (q.y, q.x) {
            (p, q)
        } else {
            (q, p)
        };
        Edge {
            x_top: top.x,
            y_top: top.y,
            y_bottom: bottom.y,
            dx: bottom.x - top.x,
            dy: bottom.y - top.y,
            x_min: p.x.min(q.x),
            x_max: p.x.max(q.x),
        }
    }

    /// The x-interval where the edge meets the horizontal line at `y`, if it does. A horizontal
    /// edge on the line meets it along its whole length.
    #[inline]
    fn crossing(&self, y: Real) -> Option<(Real, Real)> {
        if y < self.y_top || y > self.y_bottom {
            return None;
        }
        if self.dy == 0.0 {
            return Some((self.x_min, self.x_max));
        }
        // Multiply before dividing: exact for the small rationals that tests and pixel-aligned
        // meshes produce, so a centre exactly on an edge is found on it. The clamp keeps rounding
        // from pushing the crossing past the edge's own end points.
        let x = (self.x_top + (y - self.y_top) * self.dx / self.dy).clamp(self.x_min, self.x_max);
        Some((x, x))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: Real, y: Real) -> Point2 {
        Point2::new(x, y)
    }

    /// Brute-force reference: the inclusive point-in-triangle test at every pixel centre.
    fn reference(tris: &[[Point2; 3]], width: u32, height: u32) -> BitMask {
        BitMask::from_fn(width, height, |x, y| {
            let q = p(x as Real + 0.5, y as Real + 0.5);
            tris.iter().any(|[a, b, c]| {
                let e =
                    |u: &Point2, v: &Point2| (v.x - u.x) * (q.y - u.y) - (v.y - u.y) * (q.x - u.x);
                let (e0, e1, e2) = (e(a, b), e(b, c), e(c, a));
                (e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0) || (e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0)
            })
        })
    }

    #[test]
    fn a_square_of_two_triangles_covers_its_pixels() {
        // Corners at integers: centres never on an edge, 10 × 6 pixels inside.
        let pts = [p(2.0, 3.0), p(12.0, 3.0), p(12.0, 9.0), p(2.0, 9.0)];
        let mut m = BitMask::new(20, 20);
        let b = rasterize_triangles(&pts, &[[0, 1, 2], [0, 2, 3]], &mut m);
        assert_eq!(m.count_ones(), 60);
        assert_eq!(b, PixelBox::new(2, 3, 12, 9));
        assert_eq!(m.bounding_box(), b);
    }

    #[test]
    fn centres_on_edges_are_covered() {
        // Corners at half-integers: the boundary passes through pixel centres, 11 × 11 covered.
        let pts = [p(2.5, 2.5), p(12.5, 2.5), p(12.5, 12.5), p(2.5, 12.5)];
        let mut m = BitMask::new(20, 20);
        rasterize_triangles(&pts, &[[0, 1, 2], [0, 2, 3]], &mut m);
        assert_eq!(m.count_ones(), 121);
        // A lone triangle whose hypotenuse passes through centres: (x+0.5) = (y+0.5).
        let mut m = BitMask::new(20, 20);
        rasterize_triangle(p(0.5, 0.5), p(10.5, 10.5), p(10.5, 0.5), &mut m);
        assert!(
            (0..=10).all(|i| m.get(i, i)),
            "diagonal centres missing:\n{}",
            m.to_ascii()
        );
        assert_eq!(m.count_ones(), 66);
    }

    #[test]
    fn either_winding_gives_the_same_pixels() {
        let (a, b, c) = (p(1.3, 2.7), p(17.9, 5.1), p(6.2, 15.8));
        let mut cw = BitMask::new(20, 20);
        let mut ccw = BitMask::new(20, 20);
        rasterize_triangle(a, b, c, &mut cw);
        rasterize_triangle(a, c, b, &mut ccw);
        assert_eq!(cw, ccw);
        assert_eq!(cw, reference(&[[a, b, c]], 20, 20));
    }

    #[test]
    fn a_fine_grid_has_no_holes() {
        // A 13 × 9 vertex grid with irrational-ish jitter inside a quad: the union of its
        // triangles must equal the quad rasterised as two triangles.
        let corner = |u: Real, v: Real| {
            let top = p(3.3 + 60.1 * u, 4.7 + 3.0 * u);
            let bottom = p(7.9 + 52.2 * u, 40.2 + 5.5 * u);
            p(
                top.x + (bottom.x - top.x) * v,
                top.y + (bottom.y - top.y) * v,
            )
        };
        let (nu, nv) = (13usize, 9usize);
        let mut pts = Vec::new();
        for j in 0..nv {
            for i in 0..nu {
                pts.push(corner(
                    i as Real / (nu - 1) as Real,
                    j as Real / (nv - 1) as Real,
                ));
            }
        }
        let grid = crate::model::ClothGrid::new(nu, nv, 1.0, 1.0);
        let mut fine = BitMask::new(80, 50);
        rasterize_triangles(&pts, &grid.triangles(), &mut fine);
        let quad = [
            corner(0.0, 0.0),
            corner(1.0, 0.0),
            corner(1.0, 1.0),
            corner(0.0, 1.0),
        ];
        let mut coarse = BitMask::new(80, 50);
        rasterize_triangles(&quad, &[[0, 1, 2], [0, 2, 3]], &mut coarse);
        assert_eq!(
            fine,
            coarse,
            "fine:\n{}\ncoarse:\n{}",
            fine.to_ascii(),
            coarse.to_ascii()
        );
    }

    #[test]
    fn random_triangles_match_the_brute_force_test() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as Real / (1u64 << 53) as Real
        };
        for _ in 0..200 {
            let mut v = || p(next() * 90.0 - 10.0, next() * 60.0 - 10.0);
            let tri = [v(), v(), v()];
            let mut m = BitMask::new(70, 40);
            let b = rasterize_triangle(tri[0], tri[1], tri[2], &mut m);
            assert_eq!(m, reference(&[tri], 70, 40), "triangle {tri:?}");
            assert_eq!(b, m.bounding_box(), "triangle {tri:?}");
        }
    }

    #[test]
    fn off_image_parts_are_clipped() {
        let mut m = BitMask::new(100, 50);
        let b = rasterize_triangle(p(-50.0, -30.0), p(80.0, 20.0), p(-20.0, 90.0), &mut m);
        assert_eq!(
            m,
            reference(&[[p(-50.0, -30.0), p(80.0, 20.0), p(-20.0, 90.0)]], 100, 50)
        );
        assert_eq!(b, m.bounding_box());
        assert!(b.x0 == 0 && b.y0 == 0 && b.y1 == 50);
    }

    #[test]
    fn a_triangle_far_larger_than_the_image_fills_it() {
        let mut m = BitMask::new(130, 40);
        let b = rasterize_triangle(p(-1e12, -1e12), p(1e12, -1e12), p(0.0, 1e12), &mut m);
        assert_eq!(m.count_ones(), 130 * 40);
        assert_eq!(b, PixelBox::full(130, 40));
    }

    #[test]
    fn wholly_off_image_triangles_touch_nothing() {
        let mut m = BitMask::new(30, 30);
        assert!(rasterize_triangle(p(40.0, 0.0), p(50.0, 0.0), p(45.0, 20.0), &mut m).is_empty());
        assert!(rasterize_triangle(p(0.0, -40.0), p(20.0, -40.0), p(5.0, -1.0), &mut m).is_empty());
        assert_eq!(m.count_ones(), 0);
    }

    #[test]
    fn bad_vertices_skip_the_triangle() {
        let good = [p(1.0, 1.0), p(15.0, 2.0), p(5.0, 14.0)];
        let mut m = BitMask::new(20, 20);
        for bad in [p(Real::NAN, 3.0), p(3.0, Real::INFINITY), p(1e300, 0.0)] {
            assert!(rasterize_triangle(good[0], good[1], bad, &mut m).is_empty());
        }
        let pts = [Some(good[0]), Some(good[1]), None, Some(good[2])];
        assert!(rasterize_triangles(&pts, &[[0, 1, 2], [0, 1, 7]], &mut m).is_empty());
        assert_eq!(m.count_ones(), 0);
        assert!(!rasterize_triangles(&pts, &[[0, 1, 3]], &mut m).is_empty());
    }

    #[test]
    fn degenerate_triangles_are_skipped() {
        let mut m = BitMask::new(20, 20);
        assert!(rasterize_triangle(p(0.5, 0.5), p(10.5, 10.5), p(5.5, 5.5), &mut m).is_empty());
        assert!(rasterize_triangle(p(3.0, 3.0), p(3.0, 3.0), p(3.0, 3.0), &mut m).is_empty());
        assert_eq!(m.count_ones(), 0);
    }
}
