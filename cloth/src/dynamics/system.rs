use crate::math::{Mat3, Real, Vec3};

use super::multigrid::Multigrid;
use super::springs::SpringSet;
use super::stiffness::{StiffnessColumns, STIFFNESS_SCRATCH};

/// The multigrid smoother solves with each particle's 3×3 diagonal block of A plus this times
/// the absolute row sums of its off-diagonal blocks (an l1 block-Jacobi sweep). One half is the
/// least that is provably convergent, which the V-cycle needs to stay positive definite; on a
/// Laplacian it is the classic Jacobi weight 2/3.
const SMOOTHER_OFF_DIAGONAL: Real = 0.5;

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
/// per-particle diagonal terms plus per-spring, per-stencil and per-attractor terms linearised
/// at the step's start positions.
#[derive(Clone, Debug, Default)]
pub(crate) struct ImplicitSystem {
    /// `m (1 + h c)` per particle.
    pub diag: Vec<Real>,
    /// `h·drag·area` and the unit normal per particle, when air drag is on.
    pub drag: Vec<(Real, Vec3)>,
    /// `h·c` per particle on the tangential (x, z) components, where `c` is the ground's
    /// friction coefficient (force per speed); empty when no particle has friction.
    pub friction: Vec<Real>,
    /// Per spring `h² k`, the transverse factor `max(0, 1 − L/l)` and the unit direction.
    pub spring: Vec<(Real, Real, Vec3)>,
    /// Per spring, its block `h² k (s I + (1 − s) d dᵀ)` of A as `[xx, xy, xz, yy, yz, zz]`,
    /// so that `apply` is a plain symmetric 3×3 product per spring.
    pub blocks: Vec<[Real; 6]>,
    /// `h²` times the bending stencil constants.
    pub bend: Vec<Real>,
    /// The spring blocks and bending constants laid out for `apply_stiffness`.
    stiffness: StiffnessColumns,
    /// Per attractor, its linearised term of A (`attractor.rs`); empty when there are none.
    pub attraction: Vec<AttractionTerm>,
    /// The attraction terms folded by `build_preconditioner`: per particle a diagonal block
    /// (empty when there are no attractors), the rest going into `blocks`.
    attraction_diag: Vec<[Real; 6]>,
    /// The attraction terms whose corners are not joined by springs, applied one by one.
    attraction_unfolded: Vec<AttractionTerm>,
    /// Jacobi preconditioner: the inverse of A's diagonal, per particle and axis.
    pub inv_diag: Vec<Vec3>,
    /// Per particle, the multigrid smoother's block: A's diagonal block plus
    /// `SMOOTHER_OFF_DIAGONAL` times the absolute row sums of the off-diagonal blocks.
    pub smoother_blocks: Vec<Mat3>,
    /// The smoother's blocks inverted on the free components (`prepare_smoother`).
    pub smoother: Vec<Mat3>,
    pub constraint: Vec<Constraint>,
}

/// An attractor's part of A: `wᵢ wⱼ B` between corners `i` and `j` of its triangle, where
/// `B = h² K` is its symmetric 3×3 stiffness block `[xx, xy, xz, yy, yz, zz]`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct AttractionTerm {
    pub corners: [u32; 3],
    pub weights: [Real; 3],
    pub block: [Real; 6],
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

/// The symmetric block `[xx, xy, xz, yy, yz, zz]` times `v`.
#[inline]
fn block_mul(m: &[Real; 6], v: Vec3) -> Vec3 {
    Vec3::new(
        m[0] * v.x + m[1] * v.y + m[2] * v.z,
        m[1] * v.x + m[3] * v.y + m[4] * v.z,
        m[2] * v.x + m[4] * v.y + m[5] * v.z,
    )
}

#[inline]
fn dot(a: &[Vec3], b: &[Vec3]) -> Real {
    a.iter().zip(b).map(|(x, y)| x.dot(y)).sum()
}

impl ImplicitSystem {
    /// Fills the mass, spring and bending terms linearised at positions `x` for a step of `h`
    /// seconds with mass damping `damping`; clears drag and friction.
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
        self.friction.clear();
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
        self.attraction.clear();
    }

    /// Zeroes the constrained components of `v`.
    pub fn filter(&self, v: &mut [Vec3]) {
        for (x, k) in v.iter_mut().zip(&self.constraint) {
            *x = k.filter(*x);
        }
    }

    /// `t = r − A z`, filtered.
    pub fn residual(&self, r: &[Vec3], z: &[Vec3], t: &mut [Vec3]) {
        self.apply(z, t);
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
            *zi = k.filter(w * ri);
        }
    }

    /// `z += S t` for a filtered residual `t`.
    pub fn smooth(&self, t: &[Vec3], z: &mut [Vec3]) {
        for ((zi, ti), w) in z.iter_mut().zip(t).zip(&self.smoother) {
            *zi += w * ti;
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
    pub fn apply(&self, p: &[Vec3], out: &mut [Vec3]) {
        for ((o, x), &d) in out.iter_mut().zip(p).zip(&self.diag) {
            *o = x * d;
        }
        for ((o, x), &(c, n)) in out.iter_mut().zip(p).zip(&self.drag) {
            *o += n * (c * n.dot(x));
        }
        for ((o, x), &c) in out.iter_mut().zip(p).zip(&self.friction) {
            o.x += c * x.x;
            o.z += c * x.z;
        }
        self.apply_stiffness(p, out);
    }

    /// `out += h² K p`, where K = −∂f/∂x is the (positive semi-definite) stiffness.
    pub fn apply_stiffness(&self, p: &[Vec3], out: &mut [Vec3]) {
        STIFFNESS_SCRATCH.with_borrow_mut(|scratch| {
            self.stiffness.apply(p, out, scratch);
        });
        for ((o, x), m) in out.iter_mut().zip(p).zip(&self.attraction_diag) {
            *o += block_mul(m, *x);
        }
        for t in &self.attraction_unfolded {
            let [a, b, c] = t.corners.map(|i| i as usize);
            let [wa, wb, wc] = t.weights;
            let y = block_mul(&t.block, p[a] * wa + p[b] * wb + p[c] * wc);
            out[a] += y * wa;
            out[b] += y * wb;
            out[c] += y * wc;
        }
    }

    /// Folds the attraction terms into the spring blocks and a diagonal block per particle,
    /// so that `apply` costs the same however many attractors there are.
    ///
    /// A term is `a aᵀ ⊗ B` with `a = Σᵢ wᵢ eᵢ` over its corners, and with `s = Σᵢ wᵢ`,
    /// `a aᵀ = Σᵢ s wᵢ eᵢ eᵢᵀ − Σᵢ<ⱼ wᵢ wⱼ (eᵢ − eⱼ)(eᵢ − eⱼ)ᵀ`: diagonal blocks, and spring-like
    /// blocks on the triangle's edges, which are springs of the grid.
    fn fold_attraction(&mut self, springs: &SpringSet, n: usize) {
        self.attraction_diag.clear();
        self.attraction_unfolded.clear();
        if self.attraction.is_empty() {
            return;
        }
        self.attraction_diag.resize(n, [0.0; 6]);
        for t in &self.attraction {
            let pairs = [(0, 1), (0, 2), (1, 2)].map(|(i, j)| {
                let w = t.weights[i] * t.weights[j];
                let edge = springs.edge(t.corners[i], t.corners[j]);
                (w, edge)
            });
            if pairs.iter().any(|&(w, edge)| w != 0.0 && edge.is_none()) {
                self.attraction_unfolded.push(*t);
                continue;
            }
            let s: Real = t.weights.iter().sum();
            for (&c, &w) in t.corners.iter().zip(&t.weights) {
                let d = &mut self.attraction_diag[c as usize];
                for (dk, bk) in d.iter_mut().zip(&t.block) {
                    *dk += s * w * bk;
                }
            }
            for (w, edge) in pairs {
                if let (Some(e), true) = (edge, w != 0.0) {
                    for (mk, bk) in self.blocks[e].iter_mut().zip(&t.block) {
                        *mk -= w * bk;
                    }
                }
            }
        }
    }

    /// Sets the friction terms (`h·c` per particle) of a system whose preconditioner is
    /// built, and adds them to its diagonal.
    pub fn set_friction(&mut self, friction: impl Iterator<Item = Real>) {
        self.friction.clear();
        self.friction.extend(friction);
        for ((&c, inv), block) in self
            .friction
            .iter()
            .zip(&mut self.inv_diag)
            .zip(&mut self.smoother_blocks)
        {
            inv.x = 1.0 / (1.0 / inv.x + c);
            inv.z = 1.0 / (1.0 / inv.z + c);
            block[(0, 0)] += c;
            block[(2, 2)] += c;
        }
    }

    /// Fills the spring blocks, `inv_diag` and the smoother's blocks from the linearised terms.
    pub fn build_preconditioner(&mut self, springs: &SpringSet) {
        let n = self.diag.len();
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
        self.fold_attraction(springs, n);
        self.stiffness
            .fill(springs.nu, springs.nv, &self.blocks, &self.bend);
        // A's diagonal blocks, and the absolute row sums of its off-diagonal blocks.
        let mut diag: Vec<Mat3> = self.diag.iter().map(|&m| Mat3::identity() * m).collect();
        let mut off = vec![Vec3::zeros(); n];
        for (di, &(c, nrm)) in diag.iter_mut().zip(&self.drag) {
            *di += nrm * nrm.transpose() * c;
        }
        for (&[a, b], m) in springs.pairs.iter().zip(&self.blocks) {
            let block = Mat3::new(m[0], m[1], m[2], m[1], m[3], m[4], m[2], m[4], m[5]);
            diag[a as usize] += block;
            diag[b as usize] += block;
            let rows = Vec3::new(
                m[0].abs() + m[1].abs() + m[2].abs(),
                m[1].abs() + m[3].abs() + m[4].abs(),
                m[2].abs() + m[4].abs() + m[5].abs(),
            );
            off[a as usize] += rows;
            off[b as usize] += rows;
        }
        for (di, m) in diag.iter_mut().zip(&self.attraction_diag) {
            *di += Mat3::new(m[0], m[1], m[2], m[1], m[3], m[4], m[2], m[4], m[5]);
        }
        // The stencil k w wᵀ with w = (1, −2, 1), times the identity.
        for (&[a, b, c], &k) in springs.bends.iter().zip(&self.bend) {
            for (i, w_ii, w_off) in [(a, 1.0, 3.0), (b, 4.0, 4.0), (c, 1.0, 3.0)] {
                diag[i as usize] += Mat3::identity() * (w_ii * k);
                off[i as usize] += Vec3::repeat(w_off * k);
            }
        }
        // Unfolded attractors couple their corners: wᵢ² B on the diagonal, wᵢ wⱼ B off it.
        for t in &self.attraction_unfolded {
            let m = &t.block;
            let block = Mat3::new(m[0], m[1], m[2], m[1], m[3], m[4], m[2], m[4], m[5]);
            let rows = Vec3::new(
                m[0].abs() + m[1].abs() + m[2].abs(),
                m[1].abs() + m[3].abs() + m[4].abs(),
                m[2].abs() + m[4].abs() + m[5].abs(),
            );
            for (k, (&i, &w)) in t.corners.iter().zip(&t.weights).enumerate() {
                let others: Real = (1..3).map(|s| t.weights[(k + s) % 3].abs()).sum();
                diag[i as usize] += block * (w * w);
                off[i as usize] += rows * (w.abs() * others);
            }
        }
        self.inv_diag.clear();
        self.inv_diag
            .extend(diag.iter().map(|d| d.diagonal().map(|v| 1.0 / v)));
        // The off-diagonal blocks E satisfy −D₁ ≤ E ≤ D₁ with D₁ their row sums, so
        // A ≤ B + D₁ and the sweep with B + D₁/2 is convergent (2 (B + D₁/2) − A > 0); where D₁
        // is small the sweep is nearly an exact block solve.
        self.smoother_blocks.clear();
        self.smoother_blocks.extend(
            diag.iter()
                .zip(&off)
                .map(|(b, o)| b + Mat3::from_diagonal(&(o * SMOOTHER_OFF_DIAGONAL))),
        );
    }

    /// Inverts the smoother's blocks on the free components: constrained rows and columns
    /// become zero, so the smoother leaves constrained components alone and is the exact
    /// inverse of each block on the rest.
    pub fn prepare_smoother(&mut self) {
        self.smoother.clear();
        self.smoother
            .extend(
                self.smoother_blocks
                    .iter()
                    .zip(&self.constraint)
                    .map(|(m, k)| match k {
                        Constraint::Free => m.try_inverse().unwrap_or_else(Mat3::zeros),
                        Constraint::Ground => {
                            // The x–z block alone.
                            let det = m[(0, 0)] * m[(2, 2)] - m[(0, 2)] * m[(2, 0)];
                            if det > 0.0 {
                                Mat3::new(
                                    m[(2, 2)] / det,
                                    0.0,
                                    -m[(0, 2)] / det,
                                    0.0,
                                    0.0,
                                    0.0,
                                    -m[(2, 0)] / det,
                                    0.0,
                                    m[(0, 0)] / det,
                                )
                            } else {
                                Mat3::zeros()
                            }
                        }
                        Constraint::Fixed => Mat3::zeros(),
                    }),
            );
    }

    /// `z = M r` for a filtered `r`: the multigrid V-cycle where the grid has coarse levels,
    /// Jacobi otherwise.
    fn precondition(&self, mg: &mut Multigrid, r: &[Vec3], z: &mut [Vec3]) {
        if mg.is_empty() {
            for ((zi, ri), (inv, k)) in z
                .iter_mut()
                .zip(r)
                .zip(self.inv_diag.iter().zip(&self.constraint))
            {
                *zi = k.filter(ri.component_mul(inv));
            }
        } else {
            mg.precondition(self, r, z);
        }
    }

    /// Solves `A Δv = b` for the free components, with the constrained components of `dv` held at
    /// the values it comes in with (Baraff & Witkin's filtered PCG), preconditioned by `mg`
    /// (whose coarse levels must be linearised and constrained like this system). Stops when the
    /// residual in the Jacobi norm falls below `tol` relative to the right-hand side's.
    pub fn solve(
        &self,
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
        self.residual(b, dv, r);
        let mut stats = SolveStats {
            iterations: 0,
            converged: self.jacobi_norm2(r) <= threshold,
        };
        if stats.converged {
            return stats;
        }
        self.precondition(mg, r, c);
        let mut delta = dot(r, c);
        while !stats.converged && stats.iterations < max_iterations {
            self.apply(c, q);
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
            self.precondition(mg, r, s);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{ClothGrid, Fabric};

    /// `apply_stiffness` agrees with a plain loop over the springs' and stencils' particle
    /// indices, on grids with sides from 2 up.
    #[test]
    fn apply_stiffness_matches_the_element_loop() {
        for (nu, nv) in [(2, 2), (2, 5), (5, 2), (3, 3), (7, 4), (20, 20), (13, 9)] {
            let grid = ClothGrid::new(nu, nv, 1.0, 0.7);
            let springs = SpringSet::new(&grid, &Fabric::default());
            let x: Vec<Vec3> = grid
                .flat_positions(&Default::default())
                .iter()
                .enumerate()
                .map(|(i, p)| p * 1.1 + Vec3::new(0.0, 0.05 * (i as Real).sin(), 0.0))
                .collect();
            let mass = vec![0.01; grid.len()];
            let mut system = ImplicitSystem::default();
            system.linearise(&springs, &mass, &x, 0.01, 0.1);
            system.build_preconditioner(&springs);
            let v: Vec<Vec3> = (0..grid.len())
                .map(|i| {
                    let t = i as Real;
                    Vec3::new(t.cos(), (2.0 * t).sin(), (0.5 * t).cos())
                })
                .collect();
            let mut expected = vec![Vec3::zeros(); grid.len()];
            for (&[a, b], m) in springs.pairs.iter().zip(&system.blocks) {
                let y = block_mul(m, v[a as usize] - v[b as usize]);
                expected[a as usize] += y;
                expected[b as usize] -= y;
            }
            for (&[a, b, c], &k) in springs.bends.iter().zip(&system.bend) {
                let lap = (v[a as usize] + v[c as usize] - v[b as usize] * 2.0) * k;
                expected[a as usize] += lap;
                expected[c as usize] += lap;
                expected[b as usize] -= lap * 2.0;
            }
            let mut got = vec![Vec3::zeros(); grid.len()];
            system.apply_stiffness(&v, &mut got);
            for (g, e) in got.iter().zip(&expected) {
                assert!(
                    (g - e).norm() <= 1e-12 * (1.0 + e.norm()),
                    "{nu}x{nv}: {g} vs {e}"
                );
            }
        }
    }

    /// An attractor couples its corners `i`, `j` by `wᵢ wⱼ B` in A, and the Jacobi diagonal
    /// takes `wᵢ² B`'s diagonal.
    #[test]
    fn attraction_terms_couple_corners_by_weight_products() {
        // A triangle of the grid, folded into the spring blocks, and three particles that
        // springs do not join, applied term by term.
        for corners in [[5, 6, 10], [0, 5, 15]] {
            check_attraction_term(corners);
        }
    }

    fn check_attraction_term(corners: [u32; 3]) {
        let grid = ClothGrid::new(4, 4, 1.0, 1.0);
        let springs = SpringSet::new(&grid, &Fabric::default());
        let x = grid.flat_positions(&Default::default());
        let mass = vec![0.01; grid.len()];
        let mut system = ImplicitSystem::default();
        system.linearise(&springs, &mass, &x, 0.01, 0.1);
        system.build_preconditioner(&springs);
        let (inv_before, mut without) = (system.inv_diag.clone(), vec![Vec3::zeros(); 16]);
        let v: Vec<Vec3> = (0..16)
            .map(|i| Vec3::new((i as Real).sin(), 1.0, (0.3 * i as Real).cos()))
            .collect();
        system.apply(&v, &mut without);
        let term = AttractionTerm {
            corners,
            weights: [0.2, 0.3, 0.5],
            block: [2.0, 0.1, -0.2, 3.0, 0.4, 1.5],
        };
        system.attraction.push(term);
        system.build_preconditioner(&springs);
        let mut with = vec![Vec3::zeros(); 16];
        system.apply(&v, &mut with);
        let b = &term.block;
        let block = Mat3::new(b[0], b[1], b[2], b[1], b[3], b[4], b[2], b[4], b[5]);
        for p in 0..16 {
            let mut expected = without[p];
            let mut diag = inv_before[p].map(|d| 1.0 / d);
            for (&i, &wi) in term.corners.iter().zip(&term.weights) {
                if i as usize != p {
                    continue;
                }
                for (&j, &wj) in term.corners.iter().zip(&term.weights) {
                    expected += block * v[j as usize] * (wi * wj);
                }
                diag += block.diagonal() * (wi * wi);
            }
            assert!(
                (with[p] - expected).norm() < 1e-12,
                "{corners:?}, row {p}: {} vs {expected}",
                with[p]
            );
            let inv = diag.map(|d| 1.0 / d);
            assert!(
                (system.inv_diag[p] - inv).norm() < 1e-12 * inv.norm(),
                "diag {p}"
            );
        }
    }
}
