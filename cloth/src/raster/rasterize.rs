//! Scanline rasterisation of 2-D triangles into a [`BitMask`].
//!
//! Coverage rule: pixel (x, y) is covered when its centre (x + 0.5, y + 0.5) lies inside a
//! triangle or on its boundary (within [`EDGE_TOLERANCE`]). The test is inclusive so that
//! triangles sharing an edge never leave a hole between them: both compute the edge's crossing of
//! a row from the same two end points in the same order, so they agree on it to the last bit. A
//! silhouette is a union, so the double coverage of shared edges and of overlapping folds costs
//! nothing.
//!
//! Each triangle is walked row by row; a row's span is OR-ed into the mask a `u64` word at a
//! time, so the cost follows the number of rows, not of pixels.

use super::{BitMask, PixelBox};
use crate::math::{Point2, Real};

/// Largest accepted vertex coordinate magnitude, pixels. Beyond it a triangle is skipped: only a
/// vertex within nanometres of the camera plane projects that far, and such a triangle crosses the
/// plane, where its projection is no longer the triangle spanned by the projected corners. Below it
/// every product in the edge set-up is finite.
pub const MAX_COORDINATE: Real = 1e15;

/// How far outside a triangle, in pixels, a pixel centre may lie and still count as covered.
/// It makes "on the edge" robust to the rounding of the edge interpolation (about 1e-13 px for
/// image-sized coordinates) and is far too small to change any real silhouette.
pub const EDGE_TOLERANCE: Real = 1e-9;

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
    triangle_spans(a, b, c, width, height, |y, x0, x1| mask.set_span(y, x0, x1))
}

/// Walks the pixels of one triangle in a `width × height` image under the coverage rule of this
/// module, calling `span(y, x0, x1)` for each row's covered columns `x0..x1` (non-empty, clipped
/// to the image), and returns their box. Every renderer goes through here, so a colour image and
/// a silhouette of the same mesh cover exactly the same pixels.
#[inline]
pub(super) fn triangle_spans(
    a: Point2,
    b: Point2,
    c: Point2,
    width: u32,
    height: u32,
    span: impl FnMut(u32, u32, u32),
) -> PixelBox {
    if width == 0 || height == 0 || ![a, b, c].iter().all(in_range) {
        return PixelBox::EMPTY;
    }
    let area2 = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if area2 == 0.0 {
        return PixelBox::EMPTY;
    }
    // Sorting by (y, x) puts every edge's end points in the canonical order `Edge` relies on.
    let above = |p: &Point2, q: &Point2| (p.y, p.x) < (q.y, q.x);
    let (mut top, mut mid, mut bottom) = (a, b, c);
    if above(&mid, &top) {
        std::mem::swap(&mut top, &mut mid);
    }
    if above(&bottom, &mid) {
        std::mem::swap(&mut mid, &mut bottom);
        if above(&mid, &top) {
            std::mem::swap(&mut top, &mut mid);
        }
    }
    let long = Edge::new(top, bottom);
    let (upper, lower) = (Edge::new(top, mid), Edge::new(mid, bottom));
    // Rows whose centre lies in [top.y, bottom.y], clipped to the image; rows whose centre is
    // above `mid.y` (smaller y) meet the upper short edge, the others the lower one. The clamps
    // come before any conversion, so off-image coordinates cannot wrap.
    let rows = |y: Real| (y - 0.5).clamp(-1.0, height as Real);
    let first = ceil_small(rows(top.y)).max(0);
    let split = ceil_small(rows(mid.y)).max(0);
    let end = (floor_small(rows(bottom.y)) + 1).min(height as i64);
    // The long edge bounds every row on one side for the whole triangle: on the left when `mid`
    // lies right of it (y down), so rows need no min/max of the two crossings.
    let mid_right = (bottom.x - top.x) * (mid.y - top.y) < (bottom.y - top.y) * (mid.x - top.x);
    let mut spans = SpanWriter::new(width, span);
    let (upper_rows, lower_rows) = (first..split.min(end), split.max(first)..end);
    if mid_right {
        upper_rows.for_each(|y| spans.row(y as u32, &long, &upper));
        lower_rows.for_each(|y| spans.row(y as u32, &long, &lower));
    } else {
        upper_rows.for_each(|y| spans.row(y as u32, &upper, &long));
        lower_rows.for_each(|y| spans.row(y as u32, &lower, &long));
    }
    spans.touched()
}

fn in_range(p: &Point2) -> bool {
    // NaN fails both comparisons.
    p.x.abs() <= MAX_COORDINATE && p.y.abs() <= MAX_COORDINATE
}

/// `v.floor()` for values well inside the `i64` range, without the libm call that `floor` is on
/// targets lacking SSE4.1.
#[inline]
fn floor_small(v: Real) -> i64 {
    let t = v as i64;
    t - i64::from((t as Real) > v)
}

/// `v.ceil()` for values well inside the `i64` range; see [`floor_small`].
#[inline]
fn ceil_small(v: Real) -> i64 {
    let t = v as i64;
    t + i64::from((t as Real) < v)
}

/// Hands the row spans of one triangle to a sink and tracks the box they cover.
struct SpanWriter<F> {
    span: F,
    width: u32,
    column_bound: Real,
    x0: u32,
    x1: u32,
    y0: u32,
    y1: u32,
}

impl<F: FnMut(u32, u32, u32)> SpanWriter<F> {
    fn new(width: u32, span: F) -> SpanWriter<F> {
        SpanWriter {
            span,
            width,
            column_bound: width as Real + 1.0,
            x0: u32::MAX,
            x1: 0,
            y0: u32::MAX,
            y1: 0,
        }
    }

    /// Fills row `y` between the crossings of its centre line with edge `left` and edge `right`.
    #[inline(always)]
    fn row(&mut self, y: u32, left: &Edge, right: &Edge) {
        let centre = y as Real + 0.5;
        // Columns x whose centre x + 0.5 lies in [lo − ε, hi + ε] are ⌊lo + 0.5 − ε⌋..⌊hi + 0.5 + ε⌋
        // (half-open; the first bound is strict only exactly at the tolerance). Clamped to the
        // image both are ≥ 0, where truncation is floor: one instruction instead of a libm call.
        // Nothing here is NaN, so plain comparisons do (`f64::min` also handles NaN, at a cost).
        let lo = left.crossing(centre).0 + (0.5 - EDGE_TOLERANCE);
        let hi = right.crossing(centre).1 + (0.5 + EDGE_TOLERANCE);
        let lo = clamp_fast(lo, 0.0, self.column_bound);
        let hi = clamp_fast(hi, 0.0, self.column_bound);
        let (first, end) = (lo as u32, (hi as u32).min(self.width));
        if first >= end {
            return;
        }
        (self.span)(y, first, end);
        self.x0 = self.x0.min(first);
        self.x1 = self.x1.max(end);
        self.y0 = self.y0.min(y);
        self.y1 = y + 1;
    }

    fn touched(&self) -> PixelBox {
        if self.y0 == u32::MAX {
            PixelBox::EMPTY
        } else {
            PixelBox::new(self.x0, self.y0, self.x1, self.y1)
        }
    }
}

#[inline(always)]
fn min_fast(a: Real, b: Real) -> Real {
    if a < b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn max_fast(a: Real, b: Real) -> Real {
    if a > b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn clamp_fast(v: Real, lo: Real, hi: Real) -> Real {
    min_fast(max_fast(v, lo), hi)
}

/// A triangle edge with its end points in canonical (y, x) order, so that the two triangles
/// sharing it compute bit-identical row crossings whatever their vertex order.
struct Edge {
    x_top: Real,
    y_top: Real,
    /// dx/dy, 0 for a horizontal edge.
    slope: Real,
    horizontal: bool,
    x_min: Real,
    x_max: Real,
}

impl Edge {
    fn new(top: Point2, bottom: Point2) -> Edge {
        let dy = bottom.y - top.y;
        let horizontal = dy == 0.0;
        Edge {
            x_top: top.x,
            y_top: top.y,
            slope: if horizontal {
                0.0
            } else {
                (bottom.x - top.x) / dy
            },
            horizontal,
            x_min: min_fast(top.x, bottom.x),
            x_max: max_fast(top.x, bottom.x),
        }
    }

    /// The x-interval where the edge meets the horizontal line at `y`, which the caller has
    /// checked lies within the edge's y-range. A horizontal edge meets it along its whole length.
    #[inline(always)]
    fn crossing(&self, y: Real) -> (Real, Real) {
        if self.horizontal {
            return (self.x_min, self.x_max);
        }
        // The slope is computed once per edge so that rows multiply instead of divide;
        // `EDGE_TOLERANCE` absorbs its rounding. The clamp keeps rounding from pushing the
        // crossing past the edge's own end points.
        let x = clamp_fast(
            self.x_top + (y - self.y_top) * self.slope,
            self.x_min,
            self.x_max,
        );
        (x, x)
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
