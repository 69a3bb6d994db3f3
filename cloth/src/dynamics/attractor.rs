use crate::math::{Real, Vec3};

use super::error::AttractorError;

/// Barycentric weights may miss 1 by this much (their sum) or fall below 0 by this much
/// (each), to allow for rounding in whoever computed them.
const WEIGHT_TOLERANCE: Real = 1e-6;

/// What an attractor pulls its surface point toward.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AttractorTarget {
    /// A 3-D point, m: a triangulated marker.
    Point(Vec3),
    /// A line in Plücker coordinates: `direction` `d` and moment `m = p × d` for any point `p`
    /// on the line: a camera ray through a tracked image point. `(d, m)` is homogeneous, so
    /// `d` need not be unit (both are divided by `|d|`), and only the part of `m` normal to
    /// `d` counts. The pull is perpendicular to the line, toward its closest point.
    Ray { direction: Vec3, moment: Vec3 },
}

impl AttractorTarget {
    /// The line through `point` along `direction`, in Plücker coordinates.
    pub fn ray_through(point: Vec3, direction: Vec3) -> AttractorTarget {
        AttractorTarget::Ray {
            direction,
            moment: point.cross(&direction),
        }
    }

    /// The vector from `p` to the target's closest point, and the unit direction along which
    /// the target does not pull (zero for a point).
    #[inline]
    fn offset(&self, p: Vec3) -> (Vec3, Vec3) {
        match *self {
            AttractorTarget::Point(q) => (q - p, Vec3::zeros()),
            AttractorTarget::Ray { direction, moment } => {
                let s = direction.norm_squared();
                let d = direction / s.sqrt();
                // d × m / |d|² is the line's point nearest the origin.
                let to_line = direction.cross(&moment) / s - p;
                (to_line - d * d.dot(&to_line), d)
            }
        }
    }

    fn check(&self) -> Result<(), AttractorError> {
        let finite = |v: &Vec3| v.iter().all(|c| c.is_finite());
        match self {
            AttractorTarget::Point(q) if finite(q) => Ok(()),
            AttractorTarget::Ray { direction, moment } if finite(direction) && finite(moment) => {
                let s = direction.norm_squared();
                // A direction so short that |d|² underflows has no usable unit vector.
                if s > Real::MIN_POSITIVE && s.is_finite() {
                    Ok(())
                } else {
                    Err(AttractorError::ZeroDirection)
                }
            }
            _ => Err(AttractorError::NonFiniteTarget),
        }
    }
}

/// How an attractor's pull grows with the distance `d` from its surface point to its target.
/// `k` is the attractor's `stiffness`, `ε` its `softening` and `r` the offset to the target
/// (`|r| = d`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AttractionLaw {
    /// `F = k r`: a zero-length spring, `|F| = k d`; `k` in N/m. Exact in the implicit solve.
    #[default]
    Linear,
    /// `F = k r / (d² + ε²)`: `|F| = k / d` beyond the softening distance, falling smoothly to
    /// zero at the target (at most `k / 2ε`, at `d = ε`); `k` in N·m.
    Reciprocal,
    /// `F = k r / (d² + ε²)^{3/2}`: `|F| = k / d²` (the design's `1/(c d²)` with `c = 1/k`)
    /// beyond the softening distance, falling smoothly to zero at the target (at most
    /// `2k / (3√3 ε²)`, at `d = ε/√2`); `k` in N·m².
    InverseSquare,
}

/// A point on the cloth surface pulled toward a target.
///
/// The point is `Σ wᵢ xᵢ` over a triangle's three particles; the force on it is spread to
/// them as `wᵢ F`, which keeps the total force and adds no torque about the point. Attractors
/// are set per frame with [`Simulator::set_attractors`](super::Simulator::set_attractors).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Attractor {
    /// Three distinct particle indices, e.g. one of [`ClothGrid::triangles`](crate::model::ClothGrid::triangles).
    pub triangle: [u32; 3],
    /// Barycentric weights of the point in `triangle`: each ≥ 0, summing to 1.
    pub weights: [Real; 3],
    pub target: AttractorTarget,
    pub law: AttractionLaw,
    /// `k` of the law, ≥ 0; its unit depends on the law. Raising it pulls harder; the linear
    /// law stays stable at any value, the others are stabilised as described in `linearise`.
    pub stiffness: Real,
    /// `ε` of the reciprocal laws, m, > 0; the linear law ignores it. Default
    /// [`Attractor::DEFAULT_SOFTENING`]. Lowering it lets the force peak higher and closer to
    /// the target, which makes the step stiffer.
    pub softening: Real,
    /// Largest pull, N, > 0: the law's force is clipped to it. Default `INFINITY` (none);
    /// a scene's tracks get [`AttractorSettings::DEFAULT_MAX_FORCE`](crate::tracks::AttractorSettings::DEFAULT_MAX_FORCE).
    /// With a cap, a mismatched track pulls a patch of cloth astray but cannot tear it,
    /// however large the stiffness.
    pub max_force: Real,
}

impl Attractor {
    /// Softening distance unless set otherwise: about a marker's uncertainty.
    pub const DEFAULT_SOFTENING: Real = 0.01;

    /// An attractor with the default softening and no force cap.
    pub fn new(
        triangle: [u32; 3],
        weights: [Real; 3],
        target: AttractorTarget,
        law: AttractionLaw,
        stiffness: Real,
    ) -> Attractor {
        Attractor {
            triangle,
            weights,
            target,
            law,
            stiffness,
            softening: Attractor::DEFAULT_SOFTENING,
            max_force: Real::INFINITY,
        }
    }

    /// The attractor with softening distance `softening`, m.
    #[must_use]
    pub fn with_softening(self, softening: Real) -> Attractor {
        Attractor { softening, ..self }
    }

    /// The attractor with force cap `max_force`, N.
    #[must_use]
    pub fn with_max_force(self, max_force: Real) -> Attractor {
        Attractor { max_force, ..self }
    }

    /// Checks the attractor against a cloth of `particles` particles.
    pub fn validate(&self, particles: usize) -> Result<(), AttractorError> {
        if let Some(&p) = self.triangle.iter().find(|&&p| p as usize >= particles) {
            return Err(AttractorError::ParticleOutOfRange {
                particle: p as usize,
                particles,
            });
        }
        let [a, b, c] = self.triangle;
        if a == b || b == c || a == c {
            return Err(AttractorError::RepeatedParticle);
        }
        let w = self.weights;
        let sum: Real = w.iter().sum();
        if !(w.iter().all(|&x| x >= -WEIGHT_TOLERANCE) && (sum - 1.0).abs() <= WEIGHT_TOLERANCE) {
            return Err(AttractorError::NotBarycentric { weights: w });
        }
        if !(self.stiffness.is_finite() && self.stiffness >= 0.0) {
            return Err(AttractorError::BadStiffness {
                stiffness: self.stiffness,
            });
        }
        if self.law != AttractionLaw::Linear
            && !(self.softening.is_finite() && self.softening > 0.0)
        {
            return Err(AttractorError::BadSoftening {
                softening: self.softening,
            });
        }
        if self.max_force.is_nan() || self.max_force <= 0.0 {
            return Err(AttractorError::BadMaxForce {
                max_force: self.max_force,
            });
        }
        self.target.check()
    }

    /// The surface point at particle positions `x`.
    pub fn surface_point(&self, x: &[Vec3]) -> Vec3 {
        let [a, b, c] = self.triangle.map(|i| x[i as usize]);
        let [wa, wb, wc] = self.weights;
        a * wa + b * wb + c * wc
    }

    /// Distance from the surface point to the target, m.
    pub fn distance(&self, x: &[Vec3]) -> Real {
        self.target.offset(self.surface_point(x)).0.norm()
    }

    /// The force on the surface point at positions `x`, N.
    pub fn force(&self, x: &[Vec3]) -> Vec3 {
        let (r, _) = self.target.offset(self.surface_point(x));
        r * self.secant_stiffness(r.norm_squared())
    }

    /// The force on each of the triangle's particles, in `triangle` order, N. They sum to
    /// [`force`](Attractor::force).
    pub fn corner_forces(&self, x: &[Vec3]) -> [Vec3; 3] {
        let f = self.force(x);
        self.weights.map(|w| f * w)
    }

    /// Potential energy at positions `x`, J, zero at the target: the work of the clipped
    /// force from the target out to the surface point.
    pub fn energy(&self, x: &[Vec3]) -> Real {
        let d = self.distance(x);
        let Some((near, far)) = self.clipped_range() else {
            return self.law_energy(d);
        };
        let inside = self.law_energy(d.min(near)) + self.max_force * (d.clamp(near, far) - near);
        if d > far {
            inside + self.law_energy(d) - self.law_energy(far)
        } else {
            inside
        }
    }

    /// The unclipped law's energy at distance `d`, J.
    fn law_energy(&self, d: Real) -> Real {
        let (k, d2, e) = (self.stiffness, d * d, self.softening);
        // Both reciprocal forms are written so that they keep their precision near d = 0.
        match self.law {
            AttractionLaw::Linear => 0.5 * k * d2,
            AttractionLaw::Reciprocal => 0.5 * k * libm::log1p(d2 / (e * e)),
            AttractionLaw::InverseSquare => {
                // k (1/ε − 1/s) with s = √(d² + ε²), and s − ε = d² / (s + ε).
                let s = (d2 + e * e).sqrt();
                k * d2 / (e * s * (s + e))
            }
        }
    }

    /// The unclipped law's `|F|` at distance `d`, N.
    fn law_force(&self, d: Real) -> Real {
        d * self.law_secant_stiffness(d * d)
    }

    /// The distances between which the law's pull exceeds `max_force` and is clipped, if any.
    fn clipped_range(&self) -> Option<(Real, Real)> {
        let (k, e, f) = (self.stiffness, self.softening, self.max_force);
        if !f.is_finite() || k == 0.0 {
            return None;
        }
        match self.law {
            AttractionLaw::Linear => Some((f / k, Real::INFINITY)),
            AttractionLaw::Reciprocal => {
                // k d / (d² + ε²) = f  ⇔  f d² − k d + f ε² = 0.
                let disc = k * k - 4.0 * f * f * e * e;
                (disc > 0.0).then(|| {
                    let root = disc.sqrt();
                    ((k - root) / (2.0 * f), (k + root) / (2.0 * f))
                })
            }
            AttractionLaw::InverseSquare => {
                // The pull rises to its peak at ε/√2 and then falls below k/d², so one
                // crossing lies on each side; bisection finds both.
                let peak = e / Real::sqrt(2.0);
                (self.law_force(peak) > f).then(|| {
                    let near = self.crossing(0.0, peak);
                    let far = self.crossing(peak, (k / f).sqrt().max(peak));
                    (near, far)
                })
            }
        }
    }

    /// Where the law's pull crosses `max_force` between `lo` and `hi`, with the pull above it
    /// at exactly one end.
    fn crossing(&self, mut lo: Real, mut hi: Real) -> Real {
        let above_at_lo = self.law_force(lo) > self.max_force;
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if (self.law_force(mid) > self.max_force) == above_at_lo {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// `|F| / d` at squared distance `d2`: every law is `F = κ(d) r`, clipped to `max_force`.
    #[inline]
    fn secant_stiffness(&self, d2: Real) -> Real {
        let kappa = self.law_secant_stiffness(d2);
        // At d = 0 the cap's κ is infinite and the law's is kept.
        kappa.min(self.max_force / d2.sqrt())
    }

    /// The unclipped law's `|F| / d` at squared distance `d2`.
    #[inline]
    fn law_secant_stiffness(&self, d2: Real) -> Real {
        let k = self.stiffness;
        match self.law {
            AttractionLaw::Linear => k,
            AttractionLaw::Reciprocal => k / (d2 + self.softening * self.softening),
            AttractionLaw::InverseSquare => {
                let s = d2 + self.softening * self.softening;
                k / (s * s.sqrt())
            }
        }
    }

    /// The force on the surface point at `p` and the stiffness block `K ≈ −∂F/∂p` as
    /// `[xx, xy, xz, yy, yz, zz]`.
    ///
    /// The block is `κ(d) P`, with `P` the projector onto the directions the target pulls in
    /// (`I` for a point, `I − d dᵀ` for a ray). For the unclipped linear law that is the exact
    /// Jacobian. Otherwise it is the secant stiffness: exact across the offset, while along it
    /// the exact term is smaller (zero where the force is clipped, negative beyond `d = ε`
    /// for the reciprocal laws, where the pull weakens with distance) and would make the system
    /// indefinite. Overestimating a stiffness in implicit
    /// Euler only damps the motion it governs, so the step stays stable however strong the
    /// attractor (`tests/attractors.rs` sweeps the stiffness up to a peak `κ` of 1e6 N/m).
    /// The forces alone, with no Jacobian, diverge in that sweep from `k` = 10 N·m
    /// (reciprocal, `ε` = 1 cm, 20×20 cloth, default steps).
    pub(crate) fn linearise(&self, p: Vec3) -> (Vec3, [Real; 6]) {
        let (r, axis) = self.target.offset(p);
        let kappa = self.secant_stiffness(r.norm_squared());
        let a = axis;
        let block = [
            kappa * (1.0 - a.x * a.x),
            -kappa * a.x * a.y,
            -kappa * a.x * a.z,
            kappa * (1.0 - a.y * a.y),
            -kappa * a.y * a.z,
            kappa * (1.0 - a.z * a.z),
        ];
        (r * kappa, block)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn triangle() -> Vec<Vec3> {
        vec![
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.1, 1.0, 0.0),
            Vec3::new(0.1, 1.02, 0.1),
        ]
    }

    fn attractor(target: AttractorTarget, law: AttractionLaw) -> Attractor {
        Attractor::new([0, 1, 2], [0.2, 0.3, 0.5], target, law, 2.0)
    }

    const LAWS: [AttractionLaw; 3] = [
        AttractionLaw::Linear,
        AttractionLaw::Reciprocal,
        AttractionLaw::InverseSquare,
    ];

    #[test]
    fn corner_forces_sum_to_the_force_and_have_no_torque() {
        let x = triangle();
        for law in LAWS {
            let a = attractor(AttractorTarget::Point(Vec3::new(0.3, 0.5, -0.2)), law);
            let f = a.force(&x);
            let corners = a.corner_forces(&x);
            let sum: Vec3 = corners.iter().sum();
            assert!(
                (sum - f).norm() <= 1e-15 * f.norm(),
                "{law:?}: {sum} vs {f}"
            );
            let p = a.surface_point(&x);
            let torque: Vec3 = a
                .triangle
                .iter()
                .zip(&corners)
                .map(|(&i, fi)| (x[i as usize] - p).cross(fi))
                .sum();
            assert!(torque.norm() <= 1e-15, "{law:?}: torque {torque}");
        }
    }

    #[test]
    fn laws_have_their_documented_magnitudes() {
        let x = triangle();
        let p = attractor(AttractorTarget::Point(Vec3::zeros()), AttractionLaw::Linear)
            .surface_point(&x);
        // Far beyond the softening distance the reciprocal laws are k/d and k/d².
        let far = p + Vec3::new(3.0, 4.0, 0.0);
        let d: Real = 5.0;
        for (law, expected, tol) in [
            (AttractionLaw::Linear, 2.0 * d, 1e-12),
            (AttractionLaw::Reciprocal, 2.0 / d, 1e-5),
            (AttractionLaw::InverseSquare, 2.0 / (d * d), 1e-5),
        ] {
            let f = attractor(AttractorTarget::Point(far), law).force(&x).norm();
            assert!(
                (f / expected - 1.0).abs() < tol,
                "{law:?}: {f} vs {expected}"
            );
        }
    }

    #[test]
    fn reciprocal_laws_are_finite_and_bounded_near_the_target() {
        let x = triangle();
        for law in [AttractionLaw::Reciprocal, AttractionLaw::InverseSquare] {
            let base = attractor(AttractorTarget::Point(Vec3::zeros()), law);
            let p = base.surface_point(&x);
            let eps = base.softening;
            let bound = match law {
                AttractionLaw::Reciprocal => 2.0 / (2.0 * eps),
                _ => 2.0 * 2.0 / (3.0 * (3.0 as Real).sqrt() * eps * eps),
            };
            for d in [
                0.0,
                1e-300,
                1e-12,
                1e-6,
                eps / 2.0_f64.sqrt(),
                eps,
                10.0 * eps,
            ] {
                let a = Attractor {
                    target: AttractorTarget::Point(p + Vec3::new(d, 0.0, 0.0)),
                    ..base
                };
                let (f, block) = a.linearise(p);
                assert!(
                    f.iter().chain(&block).all(|v| v.is_finite()),
                    "{law:?} at {d}"
                );
                assert!(f.norm() <= bound * (1.0 + 1e-12), "{law:?} at {d}: {f}");
                assert!(a.energy(&x).is_finite());
            }
            let at_target = Attractor {
                target: AttractorTarget::Point(p),
                ..base
            };
            assert_eq!(at_target.force(&x), Vec3::zeros());
        }
    }

    #[test]
    fn ray_pull_is_perpendicular_to_the_ray_and_reaches_it() {
        let x = triangle();
        let through = Vec3::new(0.4, -0.3, 2.0);
        // Deliberately not unit: Plücker coordinates are homogeneous.
        let direction = Vec3::new(1.0, 2.0, -0.5) * 3.0;
        for law in LAWS {
            let a = attractor(AttractorTarget::ray_through(through, direction), law);
            let p = a.surface_point(&x);
            let f = a.force(&x);
            assert!(f.dot(&direction).abs() <= 1e-12 * f.norm() * direction.norm());
            // The force points from p to the closest point of the line, which is on the line
            // and at the distance the attractor reports.
            let (r, _) = a.target.offset(p);
            let foot = p + r;
            let off_line = (foot - through).cross(&direction.normalize()).norm();
            assert!(off_line < 1e-12, "foot {off_line} m off the line");
            assert!((f.normalize() - r.normalize()).norm() < 1e-12);
            assert!((a.distance(&x) - r.norm()).abs() < 1e-15);
        }
    }

    /// Clipped, every law's pull is the smaller of the law's and the cap, and the energy is
    /// still its integral, across both ends of the clipped range.
    #[test]
    fn capped_force_is_clipped_and_energy_is_its_integral() {
        let x = triangle();
        let cap = 0.5;
        for law in LAWS {
            // The weakest never reaches the cap; the others cross it once or twice.
            for k in [1e-4, 0.02, 2.0, 300.0] {
                let base = Attractor {
                    stiffness: k,
                    ..attractor(AttractorTarget::Point(Vec3::zeros()), law)
                };
                let p = base.surface_point(&x);
                let at = |d: Real, max_force: Real| Attractor {
                    target: AttractorTarget::Point(p + Vec3::new(d, 0.0, 0.0)),
                    max_force,
                    ..base
                };
                let mut d = 1e-6;
                while d < 10.0 {
                    let f = at(d, cap).force(&x).norm();
                    let law_f = at(d, Real::INFINITY).force(&x).norm();
                    assert!(
                        (f - law_f.min(cap)).abs() <= 1e-12 * law_f.max(1.0),
                        "{law:?}, k {k}, d {d}: {f} vs law {law_f}"
                    );
                    let h = d * 1e-5;
                    let de = (at(d + h, cap).energy(&x) - at(d - h, cap).energy(&x)) / (2.0 * h);
                    assert!(
                        (de - f).abs() <= 1e-4 * f + 1e-9,
                        "{law:?}, k {k}, d {d}: dE/dd {de} vs |F| {f}"
                    );
                    d *= 1.07;
                }
                let (_, block) = at(0.3, cap).linearise(p);
                assert!(block.iter().all(|v| v.is_finite()));
            }
        }
    }

    /// The linear law's block is the exact Jacobian: a finite difference of the force agrees.
    #[test]
    fn linear_block_is_minus_the_force_jacobian() {
        let p = Vec3::new(0.1, 0.2, 0.3);
        for target in [
            AttractorTarget::Point(Vec3::new(1.0, -1.0, 0.5)),
            AttractorTarget::ray_through(Vec3::new(1.0, -1.0, 0.5), Vec3::new(0.3, 0.9, -0.2)),
        ] {
            let a = attractor(target, AttractionLaw::Linear);
            let (f0, m) = a.linearise(p);
            for (axis, column) in [
                (0, [m[0], m[1], m[2]]),
                (1, [m[1], m[3], m[4]]),
                (2, [m[2], m[4], m[5]]),
            ] {
                let mut dp = Vec3::zeros();
                dp[axis] = 1e-6;
                let (f1, _) = a.linearise(p + dp);
                let jac = -(f1 - f0) / 1e-6;
                for (j, c) in jac.iter().zip(column) {
                    assert!(
                        (j - c).abs() < 1e-8,
                        "{target:?} axis {axis}: {jac} vs {column:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn invalid_attractors_are_rejected() {
        let good = attractor(
            AttractorTarget::Point(Vec3::zeros()),
            AttractionLaw::Reciprocal,
        );
        assert_eq!(good.validate(3), Ok(()));
        let cases = [
            (
                Attractor {
                    triangle: [0, 1, 3],
                    ..good
                },
                AttractorError::ParticleOutOfRange {
                    particle: 3,
                    particles: 3,
                },
            ),
            (
                Attractor {
                    triangle: [0, 1, 0],
                    ..good
                },
                AttractorError::RepeatedParticle,
            ),
            (
                Attractor {
                    weights: [0.5, 0.6, -0.1],
                    ..good
                },
                AttractorError::NotBarycentric {
                    weights: [0.5, 0.6, -0.1],
                },
            ),
            (
                Attractor {
                    weights: [0.5, 0.6, 0.1],
                    ..good
                },
                AttractorError::NotBarycentric {
                    weights: [0.5, 0.6, 0.1],
                },
            ),
            (
                Attractor {
                    stiffness: -1.0,
                    ..good
                },
                AttractorError::BadStiffness { stiffness: -1.0 },
            ),
            (
                good.with_softening(0.0),
                AttractorError::BadSoftening { softening: 0.0 },
            ),
            (
                good.with_max_force(0.0),
                AttractorError::BadMaxForce { max_force: 0.0 },
            ),
            (
                Attractor {
                    target: AttractorTarget::Point(Vec3::new(Real::NAN, 0.0, 0.0)),
                    ..good
                },
                AttractorError::NonFiniteTarget,
            ),
            (
                Attractor {
                    target: AttractorTarget::Ray {
                        direction: Vec3::zeros(),
                        moment: Vec3::zeros(),
                    },
                    ..good
                },
                AttractorError::ZeroDirection,
            ),
        ];
        for (a, expected) in cases {
            assert_eq!(a.validate(3), Err(expected), "{a:?}");
        }
        // The linear law has no use for a softening distance.
        let linear = Attractor {
            law: AttractionLaw::Linear,
            ..good
        }
        .with_softening(0.0);
        assert_eq!(linear.validate(3), Ok(()));
    }
}
