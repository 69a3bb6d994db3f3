//! `h² K p` on the regular grid, the implicit solve's inner kernel: every conjugate-gradient
//! iteration applies it about three times on the fine grid.
//!
//! It works on components (x, y and z in separate arrays) over the whole grid at once: each
//! family of elements (springs along u, along v, the cells' two diagonals, the bending stencils
//! along u and along v) is stored per particle, with zero blocks where a row ends, so that
//! every loop is a plain elementwise operation the compiler vectorises. Where the machine has
//! AVX2, a copy compiled for it runs. A particle's terms from its neighbours' elements are
//! read from shifted arrays instead of added to memory and read back: every family's terms
//! go to their own array, and one pass over the output then takes them all, so that a product
//! reads and writes its output once.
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
    /// Each family's terms, padded with zeros around (see `apply_columns`).
    along_u: [Vec<Real>; 3],
    along_v: [Vec<Real>; 3],
    diagonal: [Vec<Real>; 3],
    anti_diagonal: [Vec<Real>; 3],
    bend_u: [Vec<Real>; 3],
    bend_v: [Vec<Real>; 3],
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
        let StiffnessScratch {
            along_u,
            along_v,
            diagonal,
            anti_diagonal,
            bend_u,
            bend_v,
        } = scratch;
        let x = p.map(|v| &v[..n]);
        let at = |from: usize, to: usize| x.map(|v| &v[from..to]);
        // Each family's terms, one place on where a particle takes them shifted: `along_u[k + 1]`
        // is spring k–k+1's, `diagonal[k + 1]` and `anti_diagonal[k + 1]` cell k's,
        // `bend_u[k + 1]` and `bend_v[k + nu]` the stencils centred on k.
        products(
            along_u,
            1,
            self.along_u.all(),
            at(0, n - 1),
            at(1, n),
            n + 1,
        );
        let rows = n.saturating_sub(nu);
        if n > nu {
            let cells = rows - 1;
            products(along_v, 0, self.along_v.all(), at(0, rows), at(nu, n), rows);
            products(
                diagonal,
                1,
                self.diagonal.all(),
                at(0, cells),
                at(nu + 1, n),
                rows + 1,
            );
            products(
                anti_diagonal,
                1,
                self.anti_diagonal.all(),
                at(1, rows),
                at(nu, n - 1),
                rows + 1,
            );
        }
        stencils(bend_u, 1, &self.bend_u, x, n);
        stencils(bend_v, nu, &self.bend_v, x, n);
        for (c, o) in out.into_iter().enumerate() {
            let terms = Terms {
                nu,
                along_u: &along_u[c],
                along_v: &along_v[c],
                diagonal: &diagonal[c],
                anti_diagonal: &anti_diagonal[c],
                bend_u: &bend_u[c],
                bend_v: &bend_v[c],
            };
            let o = &mut o[..n];
            if n > nu {
                // Row 0 has no row pair below it, the last row none above it.
                let (first, rest) = o.split_at_mut(nu);
                let (middle, last) = rest.split_at_mut(rows - nu);
                take::<false, true>(first, &terms, 0);
                take::<true, true>(middle, &terms, nu);
                take::<true, false>(last, &terms, rows);
            } else {
                take::<false, false>(o, &terms, 0);
            }
        }
    }
}

/// One component of every family's terms, as `apply_columns` lays them out.
struct Terms<'a> {
    nu: usize,
    along_u: &'a [Real],
    along_v: &'a [Real],
    diagonal: &'a [Real],
    anti_diagonal: &'a [Real],
    bend_u: &'a [Real],
    bend_v: &'a [Real],
}

/// Adds every family's terms to the entries `from..from + o.len()`, each in the order of the
/// module's note: the springs along u (−left, +right); as the second row of the row pair
/// below it (`ABOVE`), −v, −(its left cell's diagonal), −(its own anti-diagonal); as the first
/// row of the pair above it (`BELOW`), +v, +(its left cell's anti-diagonal), +(its own
/// diagonal); the bending stencils along u, then along v (+before, −2·here, +after).
#[inline(always)]
fn take<const ABOVE: bool, const BELOW: bool>(o: &mut [Real], t: &Terms, from: usize) {
    let (len, nu) = (o.len(), t.nu);
    // Every slice cut to `len` up front, so that the loop needs no bounds checks.
    fn cut(v: &[Real], start: usize, len: usize) -> &[Real] {
        &v[start..start + len]
    }
    let window = |v, start| cut(v, start, len);
    let (u0, u1) = (window(t.along_u, from), window(t.along_u, from + 1));
    let (b0, b1, b2) = (
        window(t.bend_u, from),
        window(t.bend_u, from + 1),
        window(t.bend_u, from + 2),
    );
    let (c0, c1, c2) = (
        window(t.bend_v, from),
        window(t.bend_v, from + nu),
        window(t.bend_v, from + 2 * nu),
    );
    let below = from.saturating_sub(nu);
    let (va, da, ea) = if ABOVE {
        (
            window(t.along_v, below),
            window(t.diagonal, below),
            window(t.anti_diagonal, below + 1),
        )
    } else {
        (u0, u0, u0)
    };
    let (vb, eb, db) = if BELOW {
        (
            window(t.along_v, from),
            window(t.anti_diagonal, from),
            window(t.diagonal, from + 1),
        )
    } else {
        (u0, u0, u0)
    };
    for k in 0..len {
        let mut y = (o[k] - u0[k]) + u1[k];
        if ABOVE {
            y = ((y - va[k]) - da[k]) - ea[k];
        }
        if BELOW {
            y = ((y + vb[k]) + eb[k]) + db[k];
        }
        y = ((y + b0[k]) - b1[k] * 2.0) + b2[k];
        o[k] = ((y + c0[k]) - c1[k] * 2.0) + c2[k];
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

/// `t[i] = (left[i] + right[i] − mid[i]·2) k[i]`.
#[inline(always)]
fn laplacians(t: &mut [Real], left: &[Real], mid: &[Real], right: &[Real], k: &[Real]) {
    for ((((t, l), m), r), k) in t.iter_mut().zip(left).zip(mid).zip(right).zip(k) {
        *t = (l + r - m * 2.0) * k;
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
