use crate::math::{Real, Vec3};

use super::multigrid::Multigrid;
use super::springs::SpringSet;

/// Scales the l1-Jacobi smoother `1 / Σ_j |A_ij|`. Any value below 2 keeps the sweep
/// convergent (the row sums bound A's largest eigenvalue), which the V-cycle needs to stay
/// positive definite; 1.9 took 15% fewer iterations than the textbook 4/3 on a lifted corner.
const SMOOTHING_WEIGHT: Real = 1.9;

/// What a particle's velocity change is allowed to do in the solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Constraint {
    Free,
    /// Resting on the ground: the normal (y) component is prescribed.
    Ground,
    /// Driven: all three components are prescribed.
    Fixed,
}

impl Constraint {
    #[inline]
    pub(crate) fn filter(self, v: Vec3) -> Vec3 {
        match self {
            Constraint::Free => v,
            Constraint::Ground => Vec3::new(v.x, 0.0, v.z),
            Constraint::Fixed => Vec3::zeros(),
        }
    }
}

/// The implicit-Euler system `A Δv = b`, `A = M − h ∂f/∂v − h² ∂f/∂x`, stored matrix-free as
/// per-particle diagonal terms plus per-spring and per-stencil terms linearised at the step's
/// start positions.
#[derive(Clone, Debug, Default)]
pub(crate) struct ImplicitSystem {
    /// `m (1 + h c)` per particle.
    pub diag: Vec<Real>,
    /// `h·drag·area` and the unit normal per particle, when air drag is on.
    pub drag: Vec<(Real, Vec3)>,
    /// Per spring `h² k`, the transverse factor `max(0, 1 − L/l)` and the unit direction.
    pub spring: Vec<(Real, Real, Vec3)>,
    /// Per spring, its block `h² k (s I + (1 − s) d dᵀ)` of A as `[xx, xy, xz, yy, yz, zz]`,
    /// so that `apply` is a plain symmetric 3×3 product per spring.
    pub blocks: Vec<[Real; 6]>,
    /// `h²` times the bending stencil constants.
    pub bend: Vec<Real>,
    /// Jacobi preconditioner: the inverse of A's diagonal, per particle and axis.
    pub inv_diag: Vec<Vec3>,
    /// The multigrid smoother: `SMOOTHING_WEIGHT` over the absolute row sums of A, at most the
    /// inverse diagonal, per particle and axis (l1-Jacobi: convergent without an estimate of
    /// A's spectrum).
    pub smoother: Vec<Vec3>,
    pub constraint: Vec<Constraint>,
}

/// The outcome of one linear solve.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct SolveStats {
    pub iterations: u32,
    pub converged: bool,
}

/// Reusable vectors for the conjugate-gradient solve.
#[derive(Clone, Debug, Default)]
pub(crate) struct CgScratch {
    r: Vec<Vec3>,
    c: Vec<Vec3>,
    q: Vec<Vec3>,
    s: Vec<Vec3>,
}

#[inline]
fn dot(a: &[Vec3], b: &[Vec3]) -> Real {
    a.iter().zip(b).map(|(x, y)| x.dot(y)).sum()
}

impl ImplicitSystem {
    /// Fills the mass, spring and bending terms linearised at positions `x` for a step of `h`
    /// seconds with mass damping `damping`; clears drag.
    pub fn linearise(
        &mut self,
        springs: &SpringSet,
        mass: &[Real],
        x: &[Vec3],
        h: Real,
        damping: Real,
    ) {
        self.diag.clear();
        self.diag
            .extend(mass.iter().map(|&m| m * (1.0 + h * damping)));
        self.drag.clear();
        let h2 = h * h;
        self.spring.clear();
        self.spring.extend(
            springs
                .pairs
                .iter()
                .zip(&springs.rest)
                .zip(&springs.stiffness)
                .map(|((&[a, b], &l0), &k)| {
                    let delta = x[a as usize] - x[b as usize];
                    let l = delta.norm();
                    if l > 0.0 {
                        // Dropping the transverse term of compressed springs keeps A positive
                        // definite.
                        (h2 * k, (1.0 - l0 / l).max(0.0), delta / l)
                    } else {
                        (h2 * k, 0.0, Vec3::zeros())
                    }
                }),
        );
        self.bend.clear();
        self.bend
            .extend(springs.bend_stiffness.iter().map(|&k| h2 * k));
    }

    /// Zeroes the constrained components of `v`.
    pub fn filter(&self, v: &mut [Vec3]) {
        for (x, k) in v.iter_mut().zip(&self.constraint) {
            *x = k.filter(*x);
        }
    }

    /// `t = r − A z`, filtered.
    pub fn residual(&self, springs: &SpringSet, r: &[Vec3], z: &[Vec3], t: &mut [Vec3]) {
        self.apply(springs, z, t);
        for ((ti, ri), k) in t.iter_mut().zip(r).zip(&self.constraint) {
            *ti = k.filter(ri - *ti);
        }
    }

    /// `z = S r`: one smoothing sweep from zero.
    pub fn smooth_from_zero(&self, r: &[Vec3], z: &mut [Vec3]) {
        for ((zi, ri), (w, k)) in z
            .iter_mut()
            .zip(r)
            .zip(self.smoother.iter().zip(&self.constraint))
        {
            *zi = k.filter(ri.component_mul(w));
        }
    }

    /// `z += S t` for a filtered residual `t`.
    pub fn smooth(&self, t: &[Vec3], z: &mut [Vec3]) {
        for ((zi, ti), w) in z.iter_mut().zip(t).zip(&self.smoother) {
            *zi += ti.component_mul(w);
        }
    }

    /// `rᵀ D⁻¹ r` for a filtered `r`: the squared residual in the Jacobi norm.
    fn jacobi_norm2(&self, r: &[Vec3]) -> Real {
        r.iter()
            .zip(&self.inv_diag)
            .map(|(ri, inv)| ri.dot(&ri.component_mul(inv)))
            .sum()
    }

    /// Euclidean norm of the unconstrained components of `v`.
    pub fn free_norm(&self, v: &[Vec3]) -> Real {
        v.iter()
            .zip(&self.constraint)
            .map(|(x, k)| k.filter(*x).norm_squared())
            .sum::<Real>()
            .sqrt()
    }

    /// `out = A p`.
    pub fn apply(&self, springs: &SpringSet, p: &[Vec3], out: &mut [Vec3]) {
        for ((o, x), &d) in out.iter_mut().zip(p).zip(&self.diag) {
            *o = x * d;
        }
        for ((o, x), &(c, n)) in out.iter_mut().zip(p).zip(&self.drag) {
            *o += n * (c * n.dot(x));
        }
        self.apply_stiffness(springs, p, out);
    }

    /// `out += h² K p`, where K = −∂f/∂x is the (positive semi-definite) stiffness.
    pub fn apply_stiffness(&self, springs: &SpringSet, p: &[Vec3], out: &mut [Vec3]) {
        for (&[a, b], m) in springs.pairs.iter().zip(&self.blocks) {
            let (a, b) = (a as usize, b as usize);
            let dp = p[a] - p[b];
            let y = Vec3::new(
                m[0] * dp.x + m[1] * dp.y + m[2] * dp.z,
                m[1] * dp.x + m[3] * dp.y + m[4] * dp.z,
                m[2] * dp.x + m[4] * dp.y + m[5] * dp.z,
            );
            out[a] += y;
            out[b] -= y;
        }
        for (&[a, b, c], &k) in springs.bends.iter().zip(&self.bend) {
            let (a, b, c) = (a as usize, b as usize, c as usize);
            let lap = (p[a] + p[c] - p[b] * 2.0) * k;
            out[a] += lap;
            out[c] += lap;
            out[b] -= lap * 2.0;
        }
    }

    /// Fills the spring blocks, `inv_diag` and `smoother` from the linearised terms.
    pub fn build_preconditioner(&mut self, springs: &SpringSet) {
        let n = self.diag.len();
        let mut d: Vec<Vec3> = self.diag.iter().map(|&m| Vec3::repeat(m)).collect();
        // Absolute row sums of A, per particle and axis.
        let mut l1 = d.clone();
        for ((di, li), &(c, nrm)) in d.iter_mut().zip(l1.iter_mut()).zip(&self.drag) {
            *di += nrm.component_mul(&nrm) * c;
            *li += nrm.abs() * (c * nrm.abs().sum());
        }
        for (&[a, b], &(k, s, dir)) in springs.pairs.iter().zip(&self.spring) {
            let block = (Vec3::repeat(s) + dir.component_mul(&dir) * (1.0 - s)) * k;
            d[a as usize] += block;
            d[b as usize] += block;
            // The block k (s I + (1 − s) d dᵀ) sits on the diagonal and, negated, off it.
            let rows = (Vec3::repeat(s) + dir.abs() * ((1.0 - s) * dir.abs().sum())) * (2.0 * k);
            l1[a as usize] += rows;
            l1[b as usize] += rows;
        }
        for (&[a, b, c], &k) in springs.bends.iter().zip(&self.bend) {
            d[a as usize] += Vec3::repeat(k);
            d[c as usize] += Vec3::repeat(k);
            d[b as usize] += Vec3::repeat(4.0 * k);
            // The stencil k w wᵀ with w = (1, −2, 1) has row sums 4k |w_i|.
            l1[a as usize] += Vec3::repeat(4.0 * k);
            l1[c as usize] += Vec3::repeat(4.0 * k);
            l1[b as usize] += Vec3::repeat(8.0 * k);
        }
        self.blocks.clear();
        self.blocks.extend(self.spring.iter().map(|&(k, s, d)| {
            let t = k * (1.0 - s);
            [
                k * s + t * d.x * d.x,
                t * d.x * d.y,
                t * d.x * d.z,
                k * s + t * d.y * d.y,
                t * d.y * d.z,
                k * s + t * d.z * d.z,
            ]
        }));
        self.inv_diag.resize(n, Vec3::zeros());
        for (inv, di) in self.inv_diag.iter_mut().zip(&d) {
            *inv = di.map(|v| 1.0 / v);
        }
        self.smoother.resize(n, Vec3::zeros());
        // Rows dominated by their diagonal (mass, or a direction no spring stiffens) are
        // solved exactly by plain Jacobi; capping the weight there keeps the sweep from
        // overshooting them.
        for ((w, li), inv) in self.smoother.iter_mut().zip(&l1).zip(&self.inv_diag) {
            *w = li.zip_map(inv, |l, i| (SMOOTHING_WEIGHT / l).min(i));
        }
    }

    /// `z = M r` for a filtered `r`: the multigrid V-cycle where the grid has coarse levels,
    /// Jacobi otherwise.
    fn precondition(&self, springs: &SpringSet, mg: &mut Multigrid, r: &[Vec3], z: &mut [Vec3]) {
        if mg.is_empty() {
            for ((zi, ri), (inv, k)) in z
                .iter_mut()
                .zip(r)
                .zip(self.inv_diag.iter().zip(&self.constraint))
            {
                *zi = k.filter(ri.component_mul(inv));
            }
        } else {
            mg.precondition(self, springs, r, z);
        }
    }

    /// Solves `A Δv = b` for the free components, with the constrained components of `dv` held at
    /// the values it comes in with (Baraff & Witkin's filtered PCG), preconditioned by `mg`
    /// (whose coarse levels must be linearised and constrained like this system). Stops when the
    /// residual in the Jacobi norm falls below `tol` relative to the right-hand side's.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &self,
        springs: &SpringSet,
        mg: &mut Multigrid,
        b: &[Vec3],
        dv: &mut [Vec3],
        tol: Real,
        max_iterations: u32,
        cg: &mut CgScratch,
    ) -> SolveStats {
        let n = b.len();
        for v in [&mut cg.r, &mut cg.c, &mut cg.q, &mut cg.s] {
            v.resize(n, Vec3::zeros());
        }
        let CgScratch { r, c, q, s } = cg;
        // The stopping test compares the residual with the right-hand side, both measured in
        // the Jacobi norm `rᵀ D⁻¹ r` whatever preconditions the solve, so that `tol` means what
        // it means for plain Jacobi-preconditioned CG and a stronger preconditioner changes
        // only the cost, not the accuracy.
        r.copy_from_slice(b);
        self.filter(r);
        let threshold = tol * tol * self.jacobi_norm2(r);
        self.residual(springs, b, dv, r);
        let mut stats = SolveStats {
            iterations: 0,
            converged: self.jacobi_norm2(r) <= threshold,
        };
        if stats.converged {
            return stats;
        }
        self.precondition(springs, mg, r, c);
        let mut delta = dot(r, c);
        while !stats.converged && stats.iterations < max_iterations {
            self.apply(springs, c, q);
            let mut cq = 0.0;
            for ((qi, ci), k) in q.iter_mut().zip(c.iter()).zip(&self.constraint) {
                *qi = k.filter(*qi);
                cq += ci.dot(qi);
            }
            if cq <= 0.0 || !cq.is_finite() {
                break;
            }
            let alpha = delta / cq;
            let mut residual = 0.0;
            for ((((x, ci), ri), qi), inv) in dv
                .iter_mut()
                .zip(c.iter())
                .zip(r.iter_mut())
                .zip(q.iter())
                .zip(&self.inv_diag)
            {
                *x += ci * alpha;
                *ri -= qi * alpha;
                residual += ri.dot(&ri.component_mul(inv));
            }
            stats.iterations += 1;
            stats.converged = residual <= threshold;
            if stats.converged {
                break;
            }
            self.precondition(springs, mg, r, s);
            let delta_old = delta;
            delta = dot(r, s);
            let beta = delta / delta_old;
            for (ci, si) in c.iter_mut().zip(s.iter()) {
                *ci = si + *ci * beta;
            }
        }
        stats
    }
}
