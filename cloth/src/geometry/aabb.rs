use crate::math::{Real, Vec3};

/// An axis-aligned bounding box. The empty box has `min > max` and overlaps nothing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    /// The box that contains nothing; growing it by a point gives that point's box.
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::new(Real::INFINITY, Real::INFINITY, Real::INFINITY),
        max: Vec3::new(Real::NEG_INFINITY, Real::NEG_INFINITY, Real::NEG_INFINITY),
    };

    /// The box of `points`.
    pub fn around(points: impl IntoIterator<Item = Vec3>) -> Aabb {
        points.into_iter().fold(Aabb::EMPTY, Aabb::grown)
    }

    /// The box grown to contain `p`.
    #[inline]
    #[must_use]
    pub fn grown(self, p: Vec3) -> Aabb {
        Aabb {
            min: self.min.inf(&p),
            max: self.max.sup(&p),
        }
    }

    /// The smallest box containing both.
    #[inline]
    #[must_use]
    pub fn union(self, other: &Aabb) -> Aabb {
        Aabb {
            min: self.min.inf(&other.min),
            max: self.max.sup(&other.max),
        }
    }

    /// The box widened by `margin` on every side.
    #[inline]
    #[must_use]
    pub fn inflated(self, margin: Real) -> Aabb {
        let m = Vec3::repeat(margin);
        Aabb {
            min: self.min - m,
            max: self.max + m,
        }
    }

    /// Whether the boxes share a point (touching counts).
    #[inline]
    pub fn overlaps(&self, other: &Aabb) -> bool {
        self.min.x <= other.max.x
            && other.min.x <= self.max.x
            && self.min.y <= other.max.y
            && other.min.y <= self.max.y
            && self.min.z <= other.max.z
            && other.min.z <= self.max.z
    }

    /// The centre, for splitting.
    #[inline]
    pub fn centre(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Where the ray `origin + t·inv_dir⁻¹` enters the box, if it does within `[0, t_max]`.
    /// `inv_dir` is the component-wise inverse of the direction (infinite where it is zero).
    #[inline]
    pub fn ray_entry(&self, origin: &Vec3, inv_dir: &Vec3, t_max: Real) -> Option<Real> {
        let (mut t0, mut t1) = (0.0, t_max);
        for k in 0..3 {
            let a = (self.min[k] - origin[k]) * inv_dir[k];
            let b = (self.max[k] - origin[k]) * inv_dir[k];
            // A NaN (0 · ∞, a ray in the slab's boundary plane) leaves the bound as it was.
            let (near, far) = if a <= b { (a, b) } else { (b, a) };
            if near > t0 {
                t0 = near;
            }
            if far < t1 {
                t1 = far;
            }
        }
        (t0 <= t1).then_some(t0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_enters_a_box_at_its_near_face_and_misses_beside_it() {
        let b = Aabb::around([Vec3::new(1.0, -1.0, -1.0), Vec3::new(2.0, 1.0, 1.0)]);
        let inv = |d: Vec3| d.map(|c| 1.0 / c);
        let t = b.ray_entry(&Vec3::zeros(), &inv(Vec3::x()), 10.0);
        assert_eq!(t, Some(1.0));
        assert_eq!(b.ray_entry(&Vec3::zeros(), &inv(Vec3::x()), 0.5), None);
        assert_eq!(b.ray_entry(&Vec3::zeros(), &inv(-Vec3::x()), 10.0), None);
        assert_eq!(
            b.ray_entry(&Vec3::new(0.0, 2.0, 0.0), &inv(Vec3::x()), 10.0),
            None
        );
        // From inside, the entry is the origin.
        assert_eq!(
            b.ray_entry(&Vec3::new(1.5, 0.0, 0.0), &inv(Vec3::y()), 10.0),
            Some(0.0)
        );
    }

    #[test]
    fn the_empty_box_overlaps_nothing_and_union_contains_both() {
        let a = Aabb::around([Vec3::zeros(), Vec3::repeat(1.0)]);
        assert!(!Aabb::EMPTY.overlaps(&a));
        let b = Aabb::around([Vec3::repeat(2.0)]);
        assert!(!a.overlaps(&b));
        assert!(a.inflated(1.0).overlaps(&b));
        let u = a.union(&b);
        assert_eq!((u.min, u.max), (Vec3::zeros(), Vec3::repeat(2.0)));
    }
}
