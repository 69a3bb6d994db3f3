use crate::math::{Real, Vec3};

use super::aabb::Aabb;
use super::triangle::{closest_point_weights, ray_triangle};

/// Items per leaf at most. Small leaves keep the per-item tests few; the cloth's ~800
/// triangles give a tree about eight levels deep.
const LEAF_SIZE: usize = 4;

/// Deepest traversal stack: the median split keeps the depth at about log₂(items / leaf), so
/// this suffices for any item count that fits in `u32`.
const STACK: usize = 64;

/// A node of the tree, in pre-order: an inner node's children are the next node and `first`;
/// a leaf (`count > 0`) holds `items[first .. first + count]`.
#[derive(Clone, Copy, Debug)]
struct Node {
    aabb: Aabb,
    first: u32,
    count: u32,
}

/// A bounding-volume hierarchy of axis-aligned boxes over a fixed set of items (the cloth's
/// triangles), split at the median of the longest axis.
///
/// The mesh's connectivity never changes, only its positions, so the tree is built once and
/// [`refit`](Bvh::refit_with) after each move: refitting keeps every query exact, and only
/// makes it slower as the cloth folds far from the pose the tree was built in, which
/// [`rebuild_with`](Bvh::rebuild_with) repairs.
///
/// ```
/// use clothfit_cloth::geometry::Bvh;
/// use clothfit_cloth::math::Vec3;
/// use clothfit_cloth::model::ClothGrid;
///
/// let grid = ClothGrid::new(5, 5, 1.0, 1.0);
/// let (tris, x) = (grid.triangles(), grid.flat_positions(&Default::default()));
/// let bvh = Bvh::over_triangles(&tris, &x);
/// let hit = bvh
///     .ray_cast(&tris, &x, &Vec3::new(0.3, 1.0, 0.6), &Vec3::new(0.0, -1.0, 0.0))
///     .unwrap();
/// assert!((hit.distance - 1.0).abs() < 1e-12);
/// let p: Vec3 = (0..3).map(|k| x[tris[hit.triangle][k] as usize] * hit.weights[k]).sum();
/// assert!((p - Vec3::new(0.3, 0.0, 0.6)).norm() < 1e-12);
/// ```
#[derive(Clone, Debug, Default)]
pub struct Bvh {
    nodes: Vec<Node>,
    items: Vec<u32>,
    /// Each item's box, in `items` order, so leaves test their items without a lookup.
    boxes: Vec<Aabb>,
}

/// Where a ray first meets the mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// Index into the triangle list.
    pub triangle: usize,
    /// Barycentric weights of the hit in the triangle's corner order.
    pub weights: [Real; 3],
    /// Distance from the ray's origin, m (along the normalised direction).
    pub distance: Real,
}

/// A particle closer to a triangle that does not contain it than some distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VertexTrianglePair {
    pub vertex: u32,
    /// Index into the triangle list.
    pub triangle: u32,
    /// Barycentric weights of the triangle's point closest to the vertex.
    pub weights: [Real; 3],
    /// Distance from the vertex to that point, m.
    pub distance: Real,
}

/// The box of triangle `t` at positions `x`.
#[inline]
pub(crate) fn triangle_box(t: &[u32; 3], x: &[Vec3]) -> Aabb {
    Aabb::around(t.map(|i| x[i as usize]))
}

impl Bvh {
    /// A tree over items with boxes `boxes`.
    pub fn new(boxes: &[Aabb]) -> Bvh {
        let mut bvh = Bvh::default();
        bvh.rebuild_with(boxes.len(), |i| boxes[i]);
        bvh
    }

    /// A tree over `triangles` at positions `x`.
    pub fn over_triangles(triangles: &[[u32; 3]], x: &[Vec3]) -> Bvh {
        let mut bvh = Bvh::default();
        bvh.rebuild_with(triangles.len(), |i| triangle_box(&triangles[i], x));
        bvh
    }

    /// Number of items.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether the tree holds no items.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Rebuilds the tree over `len` items whose boxes `item_box` gives.
    pub fn rebuild_with(&mut self, len: usize, item_box: impl Fn(usize) -> Aabb) {
        let boxes: Vec<Aabb> = (0..len).map(item_box).collect();
        let centres: Vec<Vec3> = boxes.iter().map(Aabb::centre).collect();
        self.nodes.clear();
        self.items.clear();
        // Item indices are u32 like the mesh's particle indices: a cloth has far fewer.
        self.items.extend((0..len).map(|i| i as u32));
        if len > 0 {
            build(&mut self.nodes, &mut self.items, 0, &boxes, &centres);
        }
        self.boxes.clear();
        self.boxes
            .extend(self.items.iter().map(|&k| boxes[k as usize]));
    }

    /// Moves every box to `item_box(item)` keeping the tree's shape.
    pub fn refit_with(&mut self, item_box: impl Fn(usize) -> Aabb) {
        // Pre-order puts children after their parent, so one backward pass suffices.
        for i in (0..self.nodes.len()).rev() {
            let n = self.nodes[i];
            let aabb = if n.count > 0 {
                let range = n.first as usize..(n.first + n.count) as usize;
                let mut aabb = Aabb::EMPTY;
                for (b, &k) in self.boxes[range.clone()].iter_mut().zip(&self.items[range]) {
                    *b = item_box(k as usize);
                    aabb = aabb.union(b);
                }
                aabb
            } else {
                self.nodes[i + 1]
                    .aabb
                    .union(&self.nodes[n.first as usize].aabb)
            };
            self.nodes[i].aabb = aabb;
        }
    }

    /// Moves every box to its item's in `boxes`.
    pub fn refit(&mut self, boxes: &[Aabb]) {
        self.refit_with(|i| boxes[i]);
    }

    /// Moves every box to its triangle's at positions `x`.
    pub fn refit_triangles(&mut self, triangles: &[[u32; 3]], x: &[Vec3]) {
        self.refit_with(|i| triangle_box(&triangles[i], x));
    }

    /// Calls `f` with every item whose box overlaps `query`.
    pub fn for_each_overlap(&self, query: &Aabb, mut f: impl FnMut(usize)) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = [0u32; STACK];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let i = stack[top];
            let n = &self.nodes[i as usize];
            if !n.aabb.overlaps(query) {
                continue;
            }
            if n.count > 0 {
                let range = n.first as usize..(n.first + n.count) as usize;
                for (b, &k) in self.boxes[range.clone()].iter().zip(&self.items[range]) {
                    if b.overlaps(query) {
                        f(k as usize);
                    }
                }
            } else {
                stack[top] = i + 1;
                stack[top + 1] = n.first;
                top += 2;
            }
        }
    }

    /// The nearest item the ray `origin + t·dir` (t ≥ 0) hits: `hit(item, t_best)` tests one
    /// item and returns its ray parameter if it is hit before `t_best`. Returns the item and
    /// its parameter.
    pub fn cast_with(
        &self,
        origin: &Vec3,
        dir: &Vec3,
        mut hit: impl FnMut(usize, Real) -> Option<Real>,
    ) -> Option<(usize, Real)> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = dir.map(|c| 1.0 / c);
        let mut best: Option<(usize, Real)> = None;
        let mut stack = [(0u32, 0.0); STACK];
        let mut top = 0;
        if let Some(t) = self.nodes[0].aabb.ray_entry(origin, &inv, Real::INFINITY) {
            stack[0] = (0, t);
            top = 1;
        }
        while top > 0 {
            top -= 1;
            let (i, entry) = stack[top];
            let t_best = best.map_or(Real::INFINITY, |b| b.1);
            if entry > t_best {
                continue;
            }
            let n = &self.nodes[i as usize];
            if n.count > 0 {
                let first = n.first as usize;
                for &k in &self.items[first..first + n.count as usize] {
                    let t_best = best.map_or(Real::INFINITY, |b| b.1);
                    if let Some(t) = hit(k as usize, t_best) {
                        if t < t_best {
                            best = Some((k as usize, t));
                        }
                    }
                }
                continue;
            }
            let children = [i + 1, n.first];
            let entries =
                children.map(|c| self.nodes[c as usize].aabb.ray_entry(origin, &inv, t_best));
            // Push the farther child first so the nearer one is searched first and prunes it.
            let order = match (entries[0], entries[1]) {
                (Some(a), Some(b)) if a > b => [0, 1],
                _ => [1, 0],
            };
            for k in order {
                if let Some(t) = entries[k] {
                    stack[top] = (children[k], t);
                    top += 1;
                }
            }
        }
        best
    }

    /// The nearest hit of the ray from `origin` along `dir` on `triangles` at positions `x`, or
    /// `None` if it misses or `dir` is zero or not finite. The tree must have been built or
    /// refitted over these triangles at `x`.
    pub fn ray_cast(
        &self,
        triangles: &[[u32; 3]],
        x: &[Vec3],
        origin: &Vec3,
        dir: &Vec3,
    ) -> Option<RayHit> {
        let len = dir.norm();
        if !(len > 0.0 && len.is_finite() && origin.iter().all(|c| c.is_finite())) {
            return None;
        }
        let d = dir / len;
        let mut weights = [0.0; 3];
        let (triangle, distance) = self.cast_with(origin, &d, |k, t_best| {
            let [a, b, c] = triangles[k].map(|i| &x[i as usize]);
            match ray_triangle(origin, &d, a, b, c) {
                Some((t, w)) if t < t_best => {
                    weights = w;
                    Some(t)
                }
                _ => None,
            }
        })?;
        Some(RayHit {
            triangle,
            weights,
            distance,
        })
    }

    /// Appends to `out` every particle of `x` closer than `thickness` to a triangle of
    /// `triangles` that does not contain it, in particle order. The tree must have been built
    /// or refitted over these triangles at `x`.
    pub fn vertex_triangle_pairs(
        &self,
        triangles: &[[u32; 3]],
        x: &[Vec3],
        thickness: Real,
        out: &mut Vec<VertexTrianglePair>,
    ) {
        for (v, p) in x.iter().enumerate() {
            let vertex = v as u32;
            let query = Aabb::around([*p]).inflated(thickness);
            self.for_each_overlap(&query, |k| {
                let t = &triangles[k];
                if t.contains(&vertex) {
                    return;
                }
                let [a, b, c] = t.map(|i| &x[i as usize]);
                let weights = closest_point_weights(p, a, b, c);
                let q = a * weights[0] + b * weights[1] + c * weights[2];
                let distance = (p - q).norm();
                if distance < thickness {
                    out.push(VertexTrianglePair {
                        vertex,
                        triangle: k as u32,
                        weights,
                        distance,
                    });
                }
            });
        }
    }
}

/// Appends the subtree over `items` (which start at `offset` in the item list) to `nodes`.
fn build(
    nodes: &mut Vec<Node>,
    items: &mut [u32],
    offset: usize,
    boxes: &[Aabb],
    centres: &[Vec3],
) {
    let me = nodes.len();
    let aabb = items
        .iter()
        .fold(Aabb::EMPTY, |b, &i| b.union(&boxes[i as usize]));
    nodes.push(Node {
        aabb,
        first: offset as u32,
        count: items.len() as u32,
    });
    if items.len() <= LEAF_SIZE {
        return;
    }
    let spread = Aabb::around(items.iter().map(|&i| centres[i as usize]));
    let axis = (spread.max - spread.min).imax();
    let mid = items.len() / 2;
    // Ties broken by index, so the tree does not depend on the sort's internals.
    items.select_nth_unstable_by(mid, |&a, &b| {
        centres[a as usize][axis]
            .total_cmp(&centres[b as usize][axis])
            .then(a.cmp(&b))
    });
    let (left, right) = items.split_at_mut(mid);
    build(nodes, left, offset, boxes, centres);
    let second = nodes.len();
    build(nodes, right, offset + mid, boxes, centres);
    nodes[me].first = second as u32;
    nodes[me].count = 0;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ClothGrid;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A `n × n` cloth crumpled by random offsets of up to `amplitude` metres: many triangles
    /// overlap and lie close to non-neighbours, as in a fold.
    fn crumpled(n: usize, amplitude: Real, seed: u64) -> (Vec<[u32; 3]>, Vec<Vec3>) {
        let grid = ClothGrid::new(n, n, 1.0, 1.0);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x = grid
            .flat_positions(&Default::default())
            .iter()
            .map(|p| {
                let mut d = || rng.gen_range(-amplitude..amplitude);
                p + Vec3::new(d(), d(), d())
            })
            .collect();
        (grid.triangles(), x)
    }

    fn brute_ray(tris: &[[u32; 3]], x: &[Vec3], o: &Vec3, d: &Vec3) -> Option<(Real, Vec3)> {
        let d = d.normalize();
        tris.iter()
            .filter_map(|t| {
                let [a, b, c] = t.map(|i| &x[i as usize]);
                ray_triangle(o, &d, a, b, c).map(|(s, _)| (s, o + d * s))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
    }

    fn brute_pairs(tris: &[[u32; 3]], x: &[Vec3], h: Real) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for (v, p) in x.iter().enumerate() {
            for (k, t) in tris.iter().enumerate() {
                if t.contains(&(v as u32)) {
                    continue;
                }
                let [a, b, c] = t.map(|i| &x[i as usize]);
                let w = closest_point_weights(p, a, b, c);
                if (p - (a * w[0] + b * w[1] + c * w[2])).norm() < h {
                    out.push((v as u32, k as u32));
                }
            }
        }
        out
    }

    fn pairs(bvh: &Bvh, tris: &[[u32; 3]], x: &[Vec3], h: Real) -> Vec<(u32, u32)> {
        let mut found = Vec::new();
        bvh.vertex_triangle_pairs(tris, x, h, &mut found);
        let mut out: Vec<(u32, u32)> = found.iter().map(|p| (p.vertex, p.triangle)).collect();
        out.sort_unstable();
        out
    }

    fn check_rays(bvh: &Bvh, tris: &[[u32; 3]], x: &[Vec3], seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        for _ in 0..200 {
            let mut r = |lo: Real, hi: Real| rng.gen_range(lo..hi);
            let o = Vec3::new(r(-0.5, 1.5), r(-1.0, 1.0), r(-0.5, 1.5));
            let d = Vec3::new(r(-1.0, 1.0), r(-1.0, 1.0), r(-1.0, 1.0));
            let got = bvh.ray_cast(tris, x, &o, &d);
            let expected = brute_ray(tris, x, &o, &d);
            match (got, expected) {
                (None, None) => {}
                (Some(hit), Some((t, p))) => {
                    assert!((hit.distance - t).abs() < 1e-12, "{} vs {t}", hit.distance);
                    let q: Vec3 = (0..3)
                        .map(|k| x[tris[hit.triangle][k] as usize] * hit.weights[k])
                        .sum();
                    assert!((q - p).norm() < 1e-9, "hit point {q} vs {p}");
                }
                (got, expected) => panic!("bvh {got:?}, brute force {expected:?}"),
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        /// Ray casts and proximity pairs agree with testing every triangle, on a tree built
        /// at the positions and on one built elsewhere and refitted to them.
        #[test]
        fn queries_match_brute_force(
            seed in any::<u64>(),
            n in 2usize..12,
            amplitude in 0.001..0.3f64,
            h in 0.001..0.2f64,
        ) {
            let (tris, x) = crumpled(n, amplitude, seed);
            let built = Bvh::over_triangles(&tris, &x);
            prop_assert_eq!(built.len(), tris.len());
            let (_, elsewhere) = crumpled(n, 0.3, seed.wrapping_add(1));
            let mut refitted = Bvh::over_triangles(&tris, &elsewhere);
            refitted.refit_triangles(&tris, &x);
            let expected = brute_pairs(&tris, &x, h);
            for bvh in [&built, &refitted] {
                prop_assert_eq!(&pairs(bvh, &tris, &x, h), &expected);
                check_rays(bvh, &tris, &x, seed);
            }
        }
    }

    #[test]
    fn reported_pairs_carry_the_closest_point_and_distance() {
        let (tris, x) = crumpled(8, 0.05, 7);
        let bvh = Bvh::over_triangles(&tris, &x);
        let mut found = Vec::new();
        bvh.vertex_triangle_pairs(&tris, &x, 0.05, &mut found);
        assert!(!found.is_empty(), "a crumpled cloth has close pairs");
        for p in &found {
            let t = tris[p.triangle as usize];
            assert!(!t.contains(&p.vertex));
            let q: Vec3 = (0..3).map(|k| x[t[k] as usize] * p.weights[k]).sum();
            let d = (x[p.vertex as usize] - q).norm();
            assert!((d - p.distance).abs() < 1e-15 && d < 0.05);
        }
    }

    #[test]
    fn overlap_queries_visit_exactly_the_overlapping_boxes() {
        let boxes: Vec<Aabb> = (0..37)
            .map(|i| {
                let c = Vec3::new((i % 5) as Real, (i / 5) as Real, (i % 3) as Real);
                Aabb::around([c, c + Vec3::repeat(0.5)])
            })
            .collect();
        let bvh = Bvh::new(&boxes);
        let query = Aabb::around([Vec3::new(1.2, 2.2, 0.0), Vec3::new(3.1, 4.0, 0.6)]);
        let mut got = Vec::new();
        bvh.for_each_overlap(&query, |i| got.push(i));
        got.sort_unstable();
        let expected: Vec<usize> = (0..boxes.len())
            .filter(|&i| boxes[i].overlaps(&query))
            .collect();
        assert_eq!(got, expected);
        assert!(!expected.is_empty());
        let mut none = 0;
        Bvh::new(&[]).for_each_overlap(&query, |_| none += 1);
        assert_eq!(none, 0);
    }

    #[test]
    fn a_degenerate_ray_hits_nothing() {
        let (tris, x) = crumpled(4, 0.0 + 1e-3, 1);
        let bvh = Bvh::over_triangles(&tris, &x);
        let o = Vec3::new(0.5, 1.0, 0.5);
        assert!(bvh.ray_cast(&tris, &x, &o, &Vec3::zeros()).is_none());
        let nan = Vec3::new(Real::NAN, -1.0, 0.0);
        assert!(bvh.ray_cast(&tris, &x, &o, &nan).is_none());
        assert!(bvh.ray_cast(&tris, &x, &o, &-Vec3::y()).is_some());
    }
}
