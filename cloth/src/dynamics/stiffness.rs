//! `h² K p` on the regular grid, the implicit solve's inner kernel: every conjugate-gradient
//! iteration applies it about three times on the fine grid.
//!
//! It works on components (x, y and z in separate arrays) over the whole grid at once: each
//! family of elements (springs along u, along v, the cells' two diagonals, the bending stencils
//! along u and along v) is stored per particle, with zero blocks where a row ends, so that
//! every loop is a plain elementwise operation the compiler vectorises. Where the machine has
//! AVX2, a copy compiled for it runs. A particle's terms from its neighbours' elements are
//! read from shifted arrays instead of added to memory and read back.
//!
//! The sum is the same to the bit on every machine: each entry takes its terms in one fixed
//! order (family by family; within the springs along v and across cells, those of the row
//! pair below it before those of the row pair above), a zero block adds an exact zero, and
//! AVX2 adds and multiplies lane by lane as scalar code does (no fused multiply-add).

use std::cell::RefCell;

use crate::math::Real;

/// One family of symmetric 3×3 blocks `[xx, xy, xz, yy, yz, zz]`, an array per entry, in grid
/// order, row by row.
#[derive(Clone, Debug, Default)]
struct Blocks([Vec<Real>; 6]);

impl Blocks {
    fn fill<'a>(&mut self, blocks: impl Iterator<Item = &'a [Real; 6]>) {
        self.0.iter_mut().for_each(Vec::clear);
        for b in blocks {
            for (column, &v) in self.0.iter_mut().zip(b) {
                column.push(v);
            }
        }
    }

    /// Every block, entry by entry.
    fn all(&self) -> [&[Real]; 6] {
        self.0.each_ref().map(|c| &c[..])
    }
}

/// The spring blocks and bending constants of an `ImplicitSystem`, laid out for [`apply`]:
/// each family indexed by particle over the whole grid, with zero blocks where the family has
/// no element (past a row's end), so that every loop runs over the grid in one piece.
///
/// [`apply`]: StiffnessColumns::apply
#[derive(Clone, Debug, Default)]
pub(crate) struct StiffnessColumns {
    /// Particles along u.
    nu: usize,
    /// Springs along u, `k`–`k + 1`: `n − 1`.
    along_u: Blocks,
    /// Springs along v, `k`–`k + nu`: `n − nu`.
    along_v: Blocks,
    /// Cell diagonals `k`–`k + nu + 1`: `n − nu − 1`.
    diagonal: Blocks,
    /// Cell anti-diagonals `k + 1`–`k + nu`: `n − nu − 1`.
    anti_diagonal: Blocks,
    /// Bending stencils along u centred on each particle: `n`.
    bend_u: Vec<Real>,
    /// Bending stencils along v centred on each particle: `n`.
    bend_v: Vec<Real>,
}

/// Work arrays of [`StiffnessColumns::apply`], by component.
#[derive(Debug, Default)]
pub(crate) struct StiffnessScratch {
    /// Terms of one family, padded with zeros around (see `apply`).
    a: [Vec<Real>; 3],
    b: [Vec<Real>; 3],
    c: [Vec<Real>; 3],
}

thread_local! {
    /// Per thread, so that `apply_stiffness` keeps its `&self` signature and allocates once.
    pub(crate) static STIFFNESS_SCRATCH: RefCell<StiffnessScratch> = RefCell::default();
}

const ZERO_BLOCK: [Real; 6] = [0.0; 6];

impl StiffnessColumns {
    /// Lays out `blocks` and `bend` (in `SpringSet` order) for a grid of `nu × nv`.
    pub fn fill(&mut self, nu: usize, nv: usize, blocks: &[[Real; 6]], bend: &[Real]) {
        self.nu = nu;
        let n = nu * nv;
        let (along_u, rest) = blocks.split_at(nv * (nu - 1));
        let (along_v, cells) = rest.split_at(nu * (nv - 1));
        let (i, j) = (|k: usize| k % nu, |k: usize| k / nu);
        // The cell whose lower-left corner is k, if k has one.
        let cell = |k: usize| (i(k) + 1 < nu).then(|| j(k) * (nu - 1) + i(k));
        // Spring k–k+1 exists where k is not a row's last particle; `SpringSet` lists it j
        // places earlier (one fewer per row).
        self.along_u
            .fill((0..n - 1).map(|k| cell_or_zero(cell(k).map(|_| &along_u[k - j(k)]))));
        // `SpringSet` lists the springs along v column by column.
        self.along_v
            .fill((0..n - nu).map(|k| &along_v[i(k) * (nv - 1) + j(k)]));
        let last = n.saturating_sub(nu + 1);
        self.diagonal
            .fill((0..last).map(|k| cell_or_zero(cell(k).map(|c| &cells[2 * c]))));
        self.anti_diagonal
            .fill((0..last).map(|k| cell_or_zero(cell(k).map(|c| &cells[2 * c + 1]))));
        let (bend_u, bend_v) = bend.split_at(nv * nu.saturating_sub(2));
        self.bend_u.clear();
        self.bend_u.extend((0..n).map(|k| {
            if (1..nu - 1).contains(&i(k)) {
                bend_u[j(k) * (nu - 2) + i(k) - 1]
            } else {
                0.0
            }
        }));
        self.bend_v.clear();
        self.bend_v.extend((0..n).map(|k| {
            if (1..nv - 1).contains(&j(k)) {
                bend_v[i(k) * (nv - 2) + j(k) - 1]
            } else {
                0.0
            }
        }));
    }

    /// `out += h² K p`, both by component.
    pub fn apply(&self, p: [&[Real]; 3], out: [&mut [Real]; 3], scratch: &mut StiffnessScratch) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            unsafe { self.apply_avx2(p, out, scratch) };
            return;
        }
        self.apply_columns(p, out, scratch);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn apply_avx2(&self, p: [&[Real]; 3], out: [&mut [Real]; 3], scratch: &mut StiffnessScratch) {
        self.apply_columns(p, out, scratch);
    }

    /// [`StiffnessColumns::apply`] as the target compiles it, whatever the machine has.
    #[inline(always)]
    fn apply_columns(
        &self,
        p: [&[Real]; 3],
        out: [&mut [Real]; 3],
        scratch: &mut StiffnessScratch,
    ) {
        let (n, nu) = (self.bend_u.len(), self.nu);
        let StiffnessScratch { a, b, c } = scratch;
        let x = p.map(|v| &v[..n]);
        let mut oc = out.map(|v| &mut v[..n]);
        let at = |from: usize, to: usize| x.map(|v| &v[from..to]);
        // Along u: `a[k + 1]` is spring k's term; particle k takes −a[k], then +a[k + 1].
        products(
            &mut *a,
            1,
            self.along_u.all(),
            at(0, n - 1),
            at(1, n),
            n + 1,
        );
        for (o, t) in oc.iter_mut().zip(a.iter()) {
            take_springs(o, &t[..n], &t[1..=n]);
        }
        // Along v and across cells. Particle m of row j + 1 takes, as the second row of row
        // j's cells, −v[m − nu], −(its left cell's diagonal), −(its own anti-diagonal); then,
        // as the first row of its own cells, +v[m], +(its left cell's anti-diagonal),
        // +(its own diagonal). `b` and `c` hold the diagonals' terms one place on.
        if n > nu {
            let (cells, rows) = (n - nu - 1, n - nu);
            products(&mut *a, 0, self.along_v.all(), at(0, rows), at(nu, n), rows);
            products(
                &mut *b,
                1,
                self.diagonal.all(),
                at(0, cells),
                at(nu + 1, n),
                rows + 1,
            );
            products(
                &mut *c,
                1,
                self.anti_diagonal.all(),
                at(1, rows),
                at(nu, n - 1),
                rows + 1,
            );
            for (((o, v), d), e) in oc.iter_mut().zip(a.iter()).zip(b.iter()).zip(c.iter()) {
                take_cells(&mut o[nu..], &v[..rows], &d[..rows], &e[1..=rows], false);
            }
            for (((o, v), d), e) in oc.iter_mut().zip(a.iter()).zip(b.iter()).zip(c.iter()) {
                take_cells(&mut o[..rows], &v[..rows], &e[..rows], &d[1..=rows], true);
            }
        }
        // Bending along u: `a[k + 1]` is the stencil centred on k; particle k takes a[k],
        // −2 a[k + 1], a[k + 2]. Along v likewise, `nu` apart.
        stencils(&mut *a, 1, &self.bend_u, x, n);
        for (o, t) in oc.iter_mut().zip(a.iter()) {
            take_stencils(o, &t[..n], &t[1..=n], &t[2..n + 2]);
        }
        stencils(&mut *b, nu, &self.bend_v, x, n);
        for (o, t) in oc.iter_mut().zip(b.iter()) {
            take_stencils(o, &t[..n], &t[nu..n + nu], &t[2 * nu..n + 2 * nu]);
        }
    }
}

fn cell_or_zero(block: Option<&[Real; 6]>) -> &[Real; 6] {
    block.unwrap_or(&ZERO_BLOCK)
}

/// Grows `v` to `len` entries, never shrinking it: the levels of a multigrid share one scratch,
/// and shrinking for a coarse level would make the next fine one zero its arrays again. Every
/// loop slices the lengths it uses.
fn at_least(v: &mut Vec<Real>, len: usize) {
    if v.len() < len {
        v.resize(len, 0.0);
    }
}

/// `y[offset + k] = B[k] (a[k] − b[k])` for every block, zero elsewhere in `y[..len]`: the
/// terms of a family's springs, as `block_mul` forms them.
#[inline(always)]
fn products(
    y: &mut [Vec<Real>; 3],
    offset: usize,
    m: [&[Real]; 6],
    a: [&[Real]; 3],
    b: [&[Real]; 3],
    len: usize,
) {
    let count = m[0].len();
    let [yx, yy, yz] = y;
    let r = offset..offset + count;
    for t in [&mut *yx, &mut *yy, &mut *yz] {
        at_least(t, len);
        t[..r.start].fill(0.0);
        t[r.end..len].fill(0.0);
    }
    block_products(
        [&mut yx[r.clone()], &mut yy[r.clone()], &mut yz[r]],
        m,
        a,
        b,
    );
}

/// `y[offset + k] = (x[k − s] + x[k + s] − 2 x[k]) κ[k]` for `k` in `s..n − s`, zero elsewhere
/// in `y[..n + 2 offset]`, where `s = offset`.
#[inline(always)]
fn stencils(y: &mut [Vec<Real>; 3], s: usize, kappa: &[Real], x: [&[Real]; 3], n: usize) {
    for (t, x) in y.iter_mut().zip(x) {
        at_least(t, n + 2 * s);
        t[..2 * s].fill(0.0);
        t[n.max(2 * s)..n + 2 * s].fill(0.0);
        if n > 2 * s {
            laplacians(
                &mut t[2 * s..n],
                &x[..n - 2 * s],
                &x[s..n - s],
                &x[2 * s..n],
                &kappa[s..n - s],
            );
        }
    }
}

// The loops below take every array as its own slice argument: slices of distinct arguments
// are known not to overlap, which lets the compiler vectorise them without runtime checks.

#[inline(always)]
fn block_products(y: [&mut [Real]; 3], m: [&[Real]; 6], a: [&[Real]; 3], b: [&[Real]; 3]) {
    let [yx, yy, yz] = y;
    let [m0, m1, m2, m3, m4, m5] = m;
    let [ax, ay, az] = a;
    let [bx, by, bz] = b;
    block_products_sliced(yx, yy, yz, m0, m1, m2, m3, m4, m5, ax, ay, az, bx, by, bz);
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn block_products_sliced(
    yx: &mut [Real],
    yy: &mut [Real],
    yz: &mut [Real],
    m0: &[Real],
    m1: &[Real],
    m2: &[Real],
    m3: &[Real],
    m4: &[Real],
    m5: &[Real],
    ax: &[Real],
    ay: &[Real],
    az: &[Real],
    bx: &[Real],
    by: &[Real],
    bz: &[Real],
) {
    // Slicing every array to one length up front lets the compiler drop the bounds checks
    // from the loop (an array `map` does not, measured: 4 % more instructions in the solve).
    let len = yx.len();
    let (yy, yz) = (&mut yy[..len], &mut yz[..len]);
    let (m0, m1, m2, m3, m4, m5) = (
        &m0[..len],
        &m1[..len],
        &m2[..len],
        &m3[..len],
        &m4[..len],
        &m5[..len],
    );
    let (ax, ay, az, bx, by, bz) = (
        &ax[..len],
        &ay[..len],
        &az[..len],
        &bx[..len],
        &by[..len],
        &bz[..len],
    );
    for k in 0..len {
        let (dx, dy, dz) = (ax[k] - bx[k], ay[k] - by[k], az[k] - bz[k]);
        yx[k] = m0[k] * dx + m1[k] * dy + m2[k] * dz;
        yy[k] = m1[k] * dx + m3[k] * dy + m4[k] * dz;
        yz[k] = m2[k] * dx + m4[k] * dy + m5[k] * dz;
    }
}

/// `o[i] = (o[i] − left[i]) + right[i]`.
#[inline(always)]
fn take_springs(o: &mut [Real], left: &[Real], right: &[Real]) {
    for ((o, l), r) in o.iter_mut().zip(left).zip(right) {
        *o = (*o - l) + r;
    }
}

/// `o[i] = ((o[i] ± v[i]) ± left[i]) ± own[i]`, adding where `add`: the terms of the springs
/// along v and across cells.
#[inline(always)]
fn take_cells(o: &mut [Real], v: &[Real], left: &[Real], own: &[Real], add: bool) {
    if add {
        for (((o, v), l), w) in o.iter_mut().zip(v).zip(left).zip(own) {
            *o = ((*o + v) + l) + w;
        }
    } else {
        for (((o, v), l), w) in o.iter_mut().zip(v).zip(left).zip(own) {
            *o = ((*o - v) - l) - w;
        }
    }
}

/// `t[i] = (left[i] + right[i] − mid[i]·2) k[i]`.
#[inline(always)]
fn laplacians(t: &mut [Real], left: &[Real], mid: &[Real], right: &[Real], k: &[Real]) {
    for ((((t, l), m), r), k) in t.iter_mut().zip(left).zip(mid).zip(right).zip(k) {
        *t = (l + r - m * 2.0) * k;
    }
}

/// `o[i] = ((o[i] + before[i]) − here[i]·2) + after[i]`.
#[inline(always)]
fn take_stencils(o: &mut [Real], before: &[Real], here: &[Real], after: &[Real]) {
    for (((o, b), h), a) in o.iter_mut().zip(before).zip(here).zip(after) {
        *o = ((*o + b) - h * 2.0) + a;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::components::Components;
    use crate::math::Vec3;

    /// Blocks and constants that differ from element to element, and a vector to apply them to.
    fn columns(nu: usize, nv: usize) -> (StiffnessColumns, Components, Components) {
        let n = nu * nv;
        let springs = nv * (nu - 1) + nu * (nv - 1) + 2 * (nu - 1) * (nv - 1);
        let blocks: Vec<[Real; 6]> = (0..springs)
            .map(|s| std::array::from_fn(|e| libm::sin((s * 6 + e) as Real * 0.37)))
            .collect();
        let bends = nv * nu.saturating_sub(2) + nu * nv.saturating_sub(2);
        let bend: Vec<Real> = (0..bends).map(|b| 1.0 + libm::cos(b as Real)).collect();
        let mut c = StiffnessColumns::default();
        c.fill(nu, nv, &blocks, &bend);
        let p: Vec<Vec3> = (0..n)
            .map(|i| {
                let t = i as Real;
                Vec3::new(libm::cos(t), libm::sin(2.0 * t), libm::cos(0.5 * t) * 1e3)
            })
            .collect();
        let out: Vec<Vec3> = (0..n).map(|i| Vec3::repeat(i as Real * 1e-3)).collect();
        let (mut pc, mut oc) = (Components::default(), Components::default());
        pc.copy_from_vec3s(&p);
        oc.copy_from_vec3s(&out);
        (c, pc, oc)
    }

    /// The copy the machine runs and the target's portable one agree to the bit, and so do a
    /// fresh scratch and one left longer by a larger grid.
    #[test]
    fn the_dispatched_kernel_matches_the_portable_one_bit_for_bit() {
        let mut shared = StiffnessScratch::default();
        for (nu, nv) in [(20, 20), (2, 2), (2, 5), (5, 2), (3, 3), (7, 4), (13, 9)] {
            let (c, p, out) = columns(nu, nv);
            let mut dispatched = out.clone();
            c.apply(p.parts(), dispatched.parts_mut(), &mut shared);
            let mut portable = out;
            c.apply_columns(
                p.parts(),
                portable.parts_mut(),
                &mut StiffnessScratch::default(),
            );
            let bits = |v: &Components| -> Vec<u64> {
                v.0.iter().flatten().map(|x| x.to_bits()).collect()
            };
            assert_eq!(bits(&dispatched), bits(&portable), "{nu}x{nv}");
        }
    }
}
