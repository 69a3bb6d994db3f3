use crate::math::{Real, Vec3};

/// Barycentric weights `[wa, wb, wc]` of the point of triangle `abc` closest to `p` (each ≥ 0,
/// summing to 1), by the Voronoi-region walk of Ericson, *Real-Time Collision Detection*
/// §5.1.5. A degenerate triangle gives the closest of its corners or edges.
pub fn closest_point_weights(p: &Vec3, a: &Vec3, b: &Vec3, c: &Vec3) -> [Real; 3] {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let denom = va + vb + vc;
    if denom.is_nan() || denom <= 0.0 {
        // Collinear corners with p beside the line: the edge tests above missed only through
        // rounding; the nearest corner is close enough.
        let d = [ap.norm_squared(), bp.norm_squared(), cp.norm_squared()];
        let k = (0..3).min_by(|&i, &j| d[i].total_cmp(&d[j])).unwrap_or(0);
        let mut w = [0.0; 3];
        w[k] = 1.0;
        return w;
    }
    let v = vb / denom;
    let w = vc / denom;
    [1.0 - v - w, v, w]
}

/// Where the ray `origin + t·dir` (t ≥ 0) crosses triangle `abc`, by Möller and Trumbore
/// (1997): the ray parameter `t` and the barycentric weights `[wa, wb, wc]` of the hit. Either
/// side of the triangle counts; a ray in the triangle's plane misses.
pub fn ray_triangle(
    origin: &Vec3,
    dir: &Vec3,
    a: &Vec3,
    b: &Vec3,
    c: &Vec3,
) -> Option<(Real, [Real; 3])> {
    let e1 = b - a;
    let e2 = c - a;
    let p = dir.cross(&e2);
    let det = e1.dot(&p);
    // Relative to the edges' size, so the test does not depend on units or triangle size.
    if det.abs() <= 1e-14 * e1.norm_squared().max(e2.norm_squared()) * dir.norm() {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - a;
    let u = s.dot(&p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = dir.dot(&q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(&q) * inv;
    (t >= 0.0).then_some((t, [1.0 - u - v, u, v]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn vec3() -> impl Strategy<Value = Vec3> {
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64).prop_map(|(x, y, z)| Vec3::new(x, y, z))
    }

    fn point(w: [Real; 3], a: &Vec3, b: &Vec3, c: &Vec3) -> Vec3 {
        a * w[0] + b * w[1] + c * w[2]
    }

    proptest! {
        /// The closest point is no farther from p than any point of a fine barycentric
        /// sampling of the triangle, and its weights are barycentric.
        #[test]
        fn closest_point_beats_every_sample(p in vec3(), a in vec3(), b in vec3(), c in vec3()) {
            let w = closest_point_weights(&p, &a, &b, &c);
            prop_assert!(w.iter().all(|&x| x >= -1e-12), "{w:?}");
            prop_assert!((w.iter().sum::<Real>() - 1.0).abs() < 1e-12);
            let best = (point(w, &a, &b, &c) - p).norm();
            let n = 40;
            for i in 0..=n {
                for j in 0..=n - i {
                    let (u, v) = (i as Real / n as Real, j as Real / n as Real);
                    let q = point([1.0 - u - v, u, v], &a, &b, &c);
                    prop_assert!(best <= (q - p).norm() + 1e-9, "sample {q} beats {best}");
                }
            }
        }

        /// A ray aimed at a point inside the triangle hits it there.
        #[test]
        fn a_ray_at_an_inner_point_hits_it(
            a in vec3(), b in vec3(), c in vec3(), origin in vec3(),
            u in 0.05..0.9f64, f in 0.05..0.95f64,
        ) {
            let n = (b - a).cross(&(c - a));
            prop_assume!(n.norm() > 1e-2);
            let w = [1.0 - u - f * (1.0 - u), u, f * (1.0 - u)];
            let target = point(w, &a, &b, &c);
            let dir = target - origin;
            // Grazing rays are ill-conditioned; keep a clear angle to the plane.
            prop_assume!(dir.normalize().dot(&n.normalize()).abs() > 0.1);
            let (t, got) = ray_triangle(&origin, &dir, &a, &b, &c).expect("a hit");
            prop_assert!((t - 1.0).abs() < 1e-9, "t = {t}");
            for k in 0..3 {
                prop_assert!((got[k] - w[k]).abs() < 1e-9, "{got:?} vs {w:?}");
            }
            // Pointing away, it misses.
            prop_assert!(ray_triangle(&origin, &-dir, &a, &b, &c).is_none());
        }
    }

    #[test]
    fn a_ray_beside_the_triangle_or_in_its_plane_misses() {
        let (a, b, c) = (Vec3::zeros(), Vec3::x(), Vec3::z());
        let down = -Vec3::y();
        assert!(ray_triangle(&Vec3::new(0.8, 1.0, 0.8), &down, &a, &b, &c).is_none());
        assert!(ray_triangle(&Vec3::new(-0.5, 0.0, 0.1), &Vec3::x(), &a, &b, &c).is_none());
        let (t, w) = ray_triangle(&Vec3::new(0.25, 2.0, 0.5), &down, &a, &b, &c).unwrap();
        assert_eq!(t, 2.0);
        assert_eq!(w, [0.25, 0.25, 0.5]);
    }
}
