use crate::math::{Real, Vec3};

use super::springs::SpringSet;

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
    fn filter(self, v: Vec3) -> Vec3 {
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
    /// `h²` times the bending stencil constants.
    pub bend: Vec<Real>,
    /// Jacobi preconditioner: the inverse of A's diagonal, per particle and axis.
    pub inv_diag: Vec<Vec3>,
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
        for (&[a, b], &(k, s, d)) in springs.pairs.iter().zip(&self.spring) {
            let (a, b) = (a as usize, b as usize);
            let dp = p[a] - p[b];
            let along = d.dot(&dp);
            let y = (dp * s + d * ((1.0 - s) * along)) * k;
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

    /// Fills `inv_diag` from the system's diagonal.
    pub fn build_preconditioner(&mut self, springs: &SpringSet) {
        let n = self.diag.len();
        let mut d: Vec<Vec3> = self.diag.iter().map(|&m| Vec3::repeat(m)).collect();
        for (di, &(c, nrm)) in d.iter_mut().zip(&self.drag) {
            *di += nrm.component_mul(&nrm) * c;
        }
        for (&[a, b], &(k, s, dir)) in springs.pairs.iter().zip(&self.spring) {
            let block = (Vec3::repeat(s) + dir.component_mul(&dir) * (1.0 - s)) * k;
            d[a as usize] += block;
            d[b as usize] += block;
        }
        for (&[a, b, c], &k) in springs.bends.iter().zip(&self.bend) {
            d[a as usize] += Vec3::repeat(k);
            d[c as usize] += Vec3::repeat(k);
            d[b as usize] += Vec3::repeat(4.0 * k);
        }
        self.inv_diag.resize(n, Vec3::zeros());
        for (inv, di) in self.inv_diag.iter_mut().zip(&d) {
            *inv = di.map(|v| 1.0 / v);
        }
    }

    /// Solves `A Δv = b` for the free components, with the constrained components of `dv` held at
    /// the values it comes in with (Baraff & Witkin's filtered PCG). Stops when the preconditioned
    /// residual falls below `tol` relative to the right-hand side's.
    pub fn solve(
        &self,
        springs: &SpringSet,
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
        let filter = |v: &mut [Vec3]| {
            for (x, k) in v.iter_mut().zip(&self.constraint) {
                *x = k.filter(*x);
            }
        };
        let precondition = |r: &[Vec3], z: &mut [Vec3]| {
            for ((zi, ri), (inv, k)) in z
                .iter_mut()
                .zip(r)
                .zip(self.inv_diag.iter().zip(&self.constraint))
            {
                *zi = k.filter(ri.component_mul(inv));
            }
        };
        // The stopping test compares the residual with the right-hand side, both measured in
        // the preconditioner's norm.
        r.copy_from_slice(b);
        filter(r);
        precondition(r, s);
        let threshold = tol * tol * dot(r, s);
        self.apply(springs, dv, q);
        for ((ri, bi), qi) in r.iter_mut().zip(b).zip(q.iter()) {
            *ri = bi - qi;
        }
        filter(r);
        precondition(r, c);
        let mut delta = dot(r, c);
        let mut stats = SolveStats {
            iterations: 0,
            converged: delta <= threshold,
        };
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
            let delta_old = delta;
            delta = 0.0;
            for ((((x, ci), ri), qi), (si, inv)) in dv
                .iter_mut()
                .zip(c.iter())
                .zip(r.iter_mut())
                .zip(q.iter())
                .zip(s.iter_mut().zip(&self.inv_diag))
            {
                *x += ci * alpha;
                *ri -= qi * alpha;
                // r is already filtered, so its preconditioned image needs no filter.
                *si = ri.component_mul(inv);
                delta += ri.dot(si);
            }
            let beta = delta / delta_old;
            for (ci, si) in c.iter_mut().zip(s.iter()) {
                *ci = si + *ci * beta;
            }
            stats.iterations += 1;
            stats.converged = delta <= threshold;
        }
        stats
    }
}
