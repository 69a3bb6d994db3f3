use std::cell::RefCell;

use crate::math::{Mat3, Real, Vec3};

use super::components::{dot, dot_terms, masked, sum_from_zero, Components, Masks};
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
    /// Per component, the bit mask that keeps (all ones) or zeroes it.
    fn masks(self) -> [u64; 3] {
        match self {
            Constraint::Free => [u64::MAX; 3],
            Constraint::Ground => [u64::MAX, 0, u64::MAX],
            Constraint::Fixed => [0; 3],
        }
    }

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
    /// Jacobi preconditioner: the inverse of A's diagonal, per particle and axis, by component.
    pub inv_diag: Components,
    /// Per particle, the multigrid smoother's block: A's diagonal block plus
    /// `SMOOTHER_OFF_DIAGONAL` times the absolute row sums of the off-diagonal blocks.
    pub smoother_blocks: Vec<Mat3>,
    /// The smoother's blocks inverted on the free components (`prepare_smoother`), by
    /// entry, row by row: `smoother[3 i + j]` holds every particle's entry `(i, j)`.
    smoother: [Vec<Real>; 9],
    pub constraint: Vec<Constraint>,
    /// `constraint` as component masks (`prepare_solve`).
    masks: Masks,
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
    b: Components,
    x: Components,
    r: Components,
    c: Components,
    q: Components,
    s: Components,
}

thread_local! {
    /// Per thread, for the products on `Vec3`s (`apply`, `apply_stiffness`), which convert.
    static VEC3_SCRATCH: RefCell<(Components, Components)> = RefCell::default();
}

/// `rᵢ · (dᵢ ∘ rᵢ)` for every particle, in the order `Vec3`'s products take their terms.
fn jacobi_terms<'a>(r: &'a Components, d: &'a Components) -> impl Iterator<Item = Real> + 'a {
    let ([r0, r1, r2], [d0, d1, d2]) = (r.parts(), d.parts());
    let n = r0.len();
    let (r1, r2, d0, d1, d2) = (&r1[..n], &r2[..n], &d0[..n], &d1[..n], &d2[..n]);
    (0..n).map(move |i| r0[i] * (r0[i] * d0[i]) + r1[i] * (r1[i] * d1[i]) + r2[i] * (r2[i] * d2[i]))
}

/// One component of a product with per-particle 3×3 blocks, `w` that row of every block:
/// `z = w₀ v₀ + w₁ v₁ + w₂ v₂`, masked, or added to `z` without a mask. In the order
/// `Mat3 * Vec3` takes its terms. Slices of distinct arguments do not overlap, which lets the
/// loop vectorise.
#[inline(always)]
fn row_products(z: &mut [Real], w: [&[Real]; 3], v: [&[Real]; 3], mask: Option<&[u64]>) {
    let n = z.len();
    let ([w0, w1, w2], [v0, v1, v2]) = (w.map(|a| &a[..n]), v.map(|a| &a[..n]));
    match mask {
        Some(m) => {
            let m = &m[..n];
            for i in 0..n {
                z[i] = masked(w0[i] * v0[i] + w1[i] * v1[i] + w2[i] * v2[i], m[i]);
            }
        }
        None => {
            for i in 0..n {
                z[i] += w0[i] * v0[i] + w1[i] * v1[i] + w2[i] * v2[i];
            }
        }
    }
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

    /// The constraints as component masks (`prepare_solve` first).
    pub fn masks(&self) -> &[Vec<u64>; 3] {
        &self.masks.0
    }

    /// Zeroes the constrained components of `v` (`prepare_solve` first).
    #[inline(always)]
    pub fn filter(&self, v: &mut Components) {
        for (c, m) in v.0.iter_mut().zip(&self.masks.0) {
            for (x, &m) in c.iter_mut().zip(m) {
                *x = masked(*x, m);
            }
        }
    }

    /// `t = r − A z`, filtered.
    #[inline(always)]
    pub fn residual(&self, r: &Components, z: &Components, t: &mut Components) {
        self.apply_components(z, t);
        for ((t, r), m) in t.0.iter_mut().zip(&r.0).zip(&self.masks.0) {
            for ((t, r), &m) in t.iter_mut().zip(r).zip(m) {
                *t = masked(r - *t, m);
            }
        }
    }

    /// `z = S r`: one smoothing sweep from zero.
    #[inline(always)]
    pub fn smooth_from_zero(&self, r: &Components, z: &mut Components) {
        let w = &self.smoother;
        for ((k, zk), m) in z.0.iter_mut().enumerate().zip(&self.masks.0) {
            let row = [&w[3 * k][..], &w[3 * k + 1], &w[3 * k + 2]];
            row_products(zk, row, r.parts(), Some(m));
        }
    }

    /// `z += S t` for a filtered residual `t`.
    #[inline(always)]
    pub fn smooth(&self, t: &Components, z: &mut Components) {
        let w = &self.smoother;
        for (k, zk) in z.0.iter_mut().enumerate() {
            let row = [&w[3 * k][..], &w[3 * k + 1], &w[3 * k + 2]];
            row_products(zk, row, t.parts(), None);
        }
    }

    /// `rᵀ D⁻¹ r` for a filtered `r`: the squared residual in the Jacobi norm.
    fn jacobi_norm2(&self, r: &Components) -> Real {
        jacobi_terms(r, &self.inv_diag).sum()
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
        VEC3_SCRATCH.with_borrow_mut(|(pc, oc)| {
            pc.copy_from_vec3s(p);
            self.apply_components(pc, oc);
            oc.write_vec3s(out);
        });
    }

    /// `out += h² K p`, where K = −∂f/∂x is the (positive semi-definite) stiffness.
    pub fn apply_stiffness(&self, p: &[Vec3], out: &mut [Vec3]) {
        VEC3_SCRATCH.with_borrow_mut(|(pc, oc)| {
            pc.copy_from_vec3s(p);
            oc.copy_from_vec3s(out);
            self.add_stiffness(pc, oc);
            oc.write_vec3s(out);
        });
    }

    /// `out = A p` by component.
    #[inline(always)]
    fn apply_components(&self, p: &Components, out: &mut Components) {
        let d = &self.diag[..];
        for (o, x) in out.0.iter_mut().zip(&p.0) {
            o.clear();
            o.extend(x.iter().zip(d).map(|(x, d)| x * d));
        }
        for (i, &(c, n)) in self.drag.iter().enumerate() {
            let s = c * n.dot(&p.at(i));
            out.add_at(i, n * s);
        }
        if !self.friction.is_empty() {
            let [x, _, z] = p.parts();
            let [ox, _, oz] = out.parts_mut();
            for (o, x) in [(ox, x), (oz, z)] {
                for ((o, x), c) in o.iter_mut().zip(x).zip(&self.friction) {
                    *o += c * x;
                }
            }
        }
        self.add_stiffness(p, out);
    }

    /// `out += h² K p` by component.
    fn add_stiffness(&self, p: &Components, out: &mut Components) {
        STIFFNESS_SCRATCH.with_borrow_mut(|scratch| {
            self.stiffness.apply(p.parts(), out.parts_mut(), scratch);
        });
        for (i, m) in self.attraction_diag.iter().enumerate() {
            out.add_at(i, block_mul(m, p.at(i)));
        }
        for t in &self.attraction_unfolded {
            let [a, b, c] = t.corners.map(|i| i as usize);
            let [wa, wb, wc] = t.weights;
            let y = block_mul(&t.block, p.at(a) * wa + p.at(b) * wb + p.at(c) * wc);
            out.add_at(a, y * wa);
            out.add_at(b, y * wb);
            out.add_at(c, y * wc);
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
        let [inv_x, _, inv_z] = self.inv_diag.parts_mut();
        for (((&c, x), z), block) in self
            .friction
            .iter()
            .zip(inv_x)
            .zip(inv_z)
            .zip(&mut self.smoother_blocks)
        {
            *x = 1.0 / (1.0 / *x + c);
            *z = 1.0 / (1.0 / *z + c);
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
        for (k, inv) in self.inv_diag.0.iter_mut().enumerate() {
            inv.clear();
            inv.extend(diag.iter().map(|d| 1.0 / d[(k, k)]));
        }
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
        self.smoother.iter_mut().for_each(Vec::clear);
        let inverses = self
            .smoother_blocks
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
            });
        for w in inverses {
            for (k, entry) in self.smoother.iter_mut().enumerate() {
                entry.push(w[(k / 3, k % 3)]);
            }
        }
    }

    /// Lays out the constraints as component masks for the solve and the smoother: after the
    /// constraints are set, before `solve`.
    pub fn prepare_solve(&mut self) {
        for (k, m) in self.masks.0.iter_mut().enumerate() {
            m.clear();
            m.extend(self.constraint.iter().map(|c| c.masks()[k]));
        }
    }

    /// `z = M r` for a filtered `r`: the multigrid V-cycle where the grid has coarse levels,
    /// Jacobi otherwise.
    #[inline(always)]
    fn precondition(&self, mg: &mut Multigrid, r: &Components, z: &mut Components) {
        if mg.is_empty() {
            for (((z, r), d), m) in
                z.0.iter_mut()
                    .zip(&r.0)
                    .zip(&self.inv_diag.0)
                    .zip(&self.masks.0)
            {
                for (((z, r), d), &m) in z.iter_mut().zip(r).zip(d).zip(m) {
                    *z = masked(r * d, m);
                }
            }
        } else {
            mg.precondition(self, r, z);
        }
    }

    /// Solves `A Δv = b` for the free components, with the constrained components of `dv` held at
    /// the values it comes in with (Baraff & Witkin's filtered PCG), preconditioned by `mg`
    /// (whose coarse levels must be linearised and constrained like this system, and
    /// `prepare_solve` run on every level). Stops when the residual in the Jacobi norm falls
    /// below `tol` relative to the right-hand side's.
    /// Compiled for AVX2 where the machine has it, which gives the same result to the bit (as
    /// `stiffness.rs` explains).
    pub fn solve(
        &self,
        mg: &mut Multigrid,
        b: &[Vec3],
        dv: &mut [Vec3],
        tol: Real,
        max_iterations: u32,
        cg: &mut CgScratch,
    ) -> SolveStats {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.solve_avx2(mg, b, dv, tol, max_iterations, cg) };
        }
        self.solve_with(mg, b, dv, tol, max_iterations, cg)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn solve_avx2(
        &self,
        mg: &mut Multigrid,
        b: &[Vec3],
        dv: &mut [Vec3],
        tol: Real,
        max_iterations: u32,
        cg: &mut CgScratch,
    ) -> SolveStats {
        self.solve_with(mg, b, dv, tol, max_iterations, cg)
    }

    #[inline(always)]
    fn solve_with(
        &self,
        mg: &mut Multigrid,
        b: &[Vec3],
        dv: &mut [Vec3],
        tol: Real,
        max_iterations: u32,
        cg: &mut CgScratch,
    ) -> SolveStats {
        let n = b.len();
        debug_assert_eq!(self.masks.0[0].len(), n, "prepare_solve first");
        let CgScratch {
            b: bc,
            x,
            r,
            c,
            q,
            s,
        } = cg;
        bc.copy_from_vec3s(b);
        x.copy_from_vec3s(dv);
        for v in [&mut *c, &mut *q, &mut *s] {
            v.zeros(n);
        }
        // The stopping test compares the residual with the right-hand side, both measured in
        // the Jacobi norm `rᵀ D⁻¹ r` whatever preconditions the solve, so that `tol` means what
        // it means for plain Jacobi-preconditioned CG and a stronger preconditioner changes
        // only the cost, not the accuracy.
        r.clone_from(bc);
        self.filter(r);
        let threshold = tol * tol * self.jacobi_norm2(r);
        self.residual(bc, x, r);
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
            self.apply_components(c, q);
            self.filter(q);
            let cq = sum_from_zero(dot_terms(c, q));
            if cq <= 0.0 || !cq.is_finite() {
                break;
            }
            let alpha = delta / cq;
            for ((x, c), (r, q)) in x.0.iter_mut().zip(&c.0).zip(r.0.iter_mut().zip(&q.0)) {
                for (x, c) in x.iter_mut().zip(c) {
                    *x += c * alpha;
                }
                for (r, q) in r.iter_mut().zip(q) {
                    *r -= q * alpha;
                }
            }
            let residual = sum_from_zero(jacobi_terms(r, &self.inv_diag));
            stats.iterations += 1;
            stats.converged = residual <= threshold;
            if stats.converged {
                break;
            }
            self.precondition(mg, r, s);
            let delta_old = delta;
            delta = dot(r, s);
            let beta = delta / delta_old;
            for (c, s) in c.0.iter_mut().zip(&s.0) {
                for (c, s) in c.iter_mut().zip(s) {
                    *c = s + *c * beta;
                }
            }
        }
        x.write_vec3s(dv);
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
                .map(|(i, p)| p * 1.1 + Vec3::new(0.0, 0.05 * libm::sin(i as Real), 0.0))
                .collect();
            let mass = vec![0.01; grid.len()];
            let mut system = ImplicitSystem::default();
            system.linearise(&springs, &mass, &x, 0.01, 0.1);
            system.build_preconditioner(&springs);
            let v: Vec<Vec3> = (0..grid.len())
                .map(|i| {
                    let t = i as Real;
                    Vec3::new(libm::cos(t), libm::sin(2.0 * t), libm::cos(0.5 * t))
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
            .map(|i| Vec3::new(libm::sin(i as Real), 1.0, libm::cos(0.3 * i as Real)))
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
            let mut diag = inv_before.at(p).map(|d| 1.0 / d);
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
                (system.inv_diag.at(p) - inv).norm() < 1e-12 * inv.norm(),
                "diag {p}"
            );
        }
    }
}
