//! A geometric-multigrid V-cycle that preconditions the implicit solve on the regular grid.
//!
//! Jacobi-preconditioned CG needs iterations in proportion to the grid's side, because each
//! iteration carries information one spring further. A V-cycle smooths the short-wavelength
//! error on the fine grid and corrects the long-wavelength error on coarser grids, so the
//! iteration count stays roughly constant as the grid is refined.
//!
//! Each coarse level is the same fabric rediscretised on a grid of about half the side
//! (`SpringSet::new` on a coarse `ClothGrid`), linearised at the fine positions sampled at the
//! coarse nodes, so the coarse operators follow the cloth's current shape; the ground's
//! friction and the attractors of the level above are lumped onto each level's nodes.
//! Transfers are bilinear interpolation and its transpose; smoothing is one l1 block-Jacobi
//! sweep before and one after the coarse correction, which keeps the cycle symmetric and
//! positive definite, as CG requires of a preconditioner. Constraints are filtered on every
//! level, so the cycle works on the free components only.

use crate::math::{Real, Vec3};
use crate::model::{ClothGrid, Fabric};

use super::components::{masked, Components};
use super::springs::SpringSet;
use super::system::{AttractionTerm, ImplicitSystem};

/// Grids whose shorter side has fewer particles than this are solved with plain Jacobi: below
/// about 12×12 a V-cycle costs more than the iterations it saves (measured on a lifted corner).
const MIN_MULTIGRID_SIDE: usize = 12;
/// Grids whose shorter side has fewer particles than this are not coarsened further.
const MIN_COARSENED_SIDE: usize = 5;
/// Jacobi sweeps on the coarsest grid (3×3 to 4×4 particles); more do not cut iterations.
const COARSEST_SWEEPS: usize = 4;

/// Bilinear weights: each node of the target grid as a blend of up to four source nodes.
type Stencil = [(u32, Real); 4];

/// One coarse level and its work vectors.
#[derive(Clone, Debug)]
struct Level {
    springs: SpringSet,
    mass: Vec<Real>,
    /// Per node of the next finer level: its bilinear interpolation from this level.
    prolong: Vec<Stencil>,
    /// `prolong` laid out row by row for the V-cycle.
    interpolate: Prolongation,
    /// The transpose of `prolong`: per node of this level, the finer nodes it interpolates
    /// and their weights, in the finer nodes' order.
    restrict: Restriction,
    /// Per node of this level: its position as a bilinear blend of the next finer level's.
    sample: Vec<Stencil>,
    /// Per node of this level: the nearest node of the next finer level, whose constraint it
    /// takes.
    nearest: Vec<u32>,
    /// Per node of the next finer level: the node of this level that weighs most in its
    /// interpolation, onto which its attractors are lumped.
    lump: Vec<u32>,
    system: ImplicitSystem,
    positions: Vec<Vec3>,
    r: Components,
    z: Components,
    t: Components,
    /// Work vector for this level's friction terms, lumped from the next finer level.
    friction: Vec<Real>,
}

/// The coarse levels below a fine grid (none for a grid too small to coarsen).
#[derive(Clone, Debug, Default)]
pub(crate) struct Multigrid {
    levels: Vec<Level>,
    /// Work vector for the fine level's residual.
    fine_t: Components,
}

/// For each of `to` nodes along a line, the two of `from` nodes (and weights) that interpolate
/// it, both lines spanning the same length.
fn line_weights(from: usize, to: usize) -> Vec<[(usize, Real); 2]> {
    (0..to)
        .map(|t| {
            let s = t as Real * (from - 1) as Real / (to - 1) as Real;
            let lo = (s.floor() as usize).min(from - 2);
            let w = s - lo as Real;
            [(lo, 1.0 - w), (lo + 1, w)]
        })
        .collect()
}

/// Bilinear weights from grid `from` to each node of grid `to` (same rectangle).
fn grid_weights(from: &ClothGrid, to: &ClothGrid) -> Vec<Stencil> {
    let wu = line_weights(from.nu, to.nu);
    let wv = line_weights(from.nv, to.nv);
    let mut out = Vec::with_capacity(to.len());
    for pv in &wv {
        for pu in &wu {
            let mut s = [(0, 0.0); 4];
            for (k, ((j, a), (i, b))) in pv
                .iter()
                .flat_map(|v| pu.iter().map(move |u| (*v, *u)))
                .enumerate()
            {
                s[k] = (from.index(i, j) as u32, a * b);
            }
            out.push(s);
        }
    }
    out
}

impl Multigrid {
    /// The levels below `grid` for `fabric`; none for a grid too small to gain from them.
    pub fn new(grid: &ClothGrid, fabric: &Fabric) -> Multigrid {
        let mut levels = Vec::new();
        let mut finer = grid.clone();
        if grid.nu.min(grid.nv) < MIN_MULTIGRID_SIDE {
            return Multigrid::default();
        }
        while finer.nu.min(finer.nv) >= MIN_COARSENED_SIDE {
            let coarse = ClothGrid::new(
                finer.nu.div_ceil(2),
                finer.nv.div_ceil(2),
                finer.width,
                finer.height,
            );
            let sample = grid_weights(&finer, &coarse);
            let prolong = grid_weights(&coarse, &finer);
            let nearest = sample.iter().map(heaviest).collect();
            let lump = prolong.iter().map(heaviest).collect();
            let restrict = Restriction::new(&prolong, coarse.len());
            let interpolate = Prolongation::new(&prolong, &finer, &coarse);
            let n = coarse.len();
            let zeros = || {
                let mut v = Components::default();
                v.zeros(n);
                v
            };
            levels.push(Level {
                springs: SpringSet::new(&coarse, fabric),
                mass: coarse
                    .particle_areas()
                    .iter()
                    .map(|a| a * fabric.density)
                    .collect(),
                prolong,
                interpolate,
                restrict,
                sample,
                nearest,
                lump,
                system: ImplicitSystem::default(),
                positions: vec![Vec3::zeros(); n],
                r: zeros(),
                z: zeros(),
                t: zeros(),
                friction: vec![0.0; n],
            });
            finer = coarse;
        }
        Multigrid {
            levels,
            fine_t: Components::default(),
        }
    }

    /// True when the grid is too small to coarsen and plain Jacobi is used.
    pub fn is_empty(&self) -> bool {
        self.levels.is_empty()
    }

    /// Linearises every coarse level at the fine positions `x`, with step `h` and mass damping
    /// `damping`, and the fine level's `attraction` terms lumped onto each level's nodes.
    ///
    /// Air drag is left out of the coarse levels: it only weakens the correction. Attractors
    /// are not: a strong one (`h² κ` above its particles' mass) left out makes the coarse
    /// correction overshoot where it pulls, and CG then needs several times the iterations.
    /// The cycle stays symmetric positive definite because any symmetric positive coarse
    /// operator keeps it so as long as the fine smoother converges.
    pub fn linearise(&mut self, x: &[Vec3], h: Real, damping: Real, attraction: &[AttractionTerm]) {
        for k in 0..self.levels.len() {
            let (finer_levels, rest) = self.levels.split_at_mut(k);
            let level = &mut rest[0];
            let (finer, finer_terms) = match finer_levels.last() {
                Some(f) => (&f.positions[..], &f.system.attraction[..]),
                None => (x, attraction),
            };
            for (p, s) in level.positions.iter_mut().zip(&level.sample) {
                *p = s.iter().map(|&(i, w)| finer[i as usize] * w).sum();
            }
            level
                .system
                .linearise(&level.springs, &level.mass, &level.positions, h, damping);
            let lump = &level.lump;
            level
                .system
                .attraction
                .extend(finer_terms.iter().map(|t| lumped(t, lump)));
            level.system.build_preconditioner(&level.springs);
        }
    }

    /// Lumps the fine level's ground-friction terms (`h·c` per particle) onto every coarse
    /// level, each coarse node taking the sum of its finer nodes' terms weighted by their
    /// interpolation from it: the row sums of the Galerkin product `Pᵀ C P`. Without them the
    /// coarse correction moves resting cloth as if it slid freely, and CG needed about a
    /// quarter more iterations (README, Benchmarks).
    pub fn set_friction(&mut self, fine: &[Real]) {
        for k in 0..self.levels.len() {
            let (finer_levels, rest) = self.levels.split_at_mut(k);
            let level = &mut rest[0];
            let finer = finer_levels.last().map_or(fine, |f| &f.system.friction[..]);
            level.friction.iter_mut().for_each(|c| *c = 0.0);
            for (&c, p) in finer.iter().zip(&level.prolong) {
                for &(node, w) in p {
                    level.friction[node as usize] += w * c;
                }
            }
            level.system.set_friction(level.friction.iter().copied());
        }
    }

    /// Gives each coarse node the constraint of its nearest finer node and prepares every
    /// level's solve and smoother for the constraints, the fine level's included.
    pub fn set_constraints(&mut self, fine: &mut ImplicitSystem) {
        fine.prepare_solve();
        if self.levels.is_empty() {
            return;
        }
        fine.prepare_smoother();
        let mut finer = &fine.constraint[..];
        for level in &mut self.levels {
            level.system.constraint.clear();
            level
                .system
                .constraint
                .extend(level.nearest.iter().map(|&i| finer[i as usize]));
            level.system.prepare_solve();
            level.system.prepare_smoother();
            finer = &level.system.constraint;
        }
    }

    /// `z = M r` for the V-cycle `M` on the fine system; `r` must be filtered.
    pub fn precondition(&mut self, system: &ImplicitSystem, r: &Components, z: &mut Components) {
        let Multigrid { levels, fine_t } = self;
        if fine_t.len() != r.len() {
            fine_t.zeros(r.len());
        }
        vcycle(system, r, z, fine_t, levels);
    }
}

/// A transposed interpolation, row by row: the restriction `Pᵀ` as a gather, which takes
/// each coarse node's terms in the order the scatter over the finer nodes would add them, and
/// without its chain of dependent stores into the same few coarse nodes.
#[derive(Clone, Debug, Default)]
struct Restriction {
    /// Row `c` is `terms[starts[c]..starts[c + 1]]`.
    starts: Vec<u32>,
    terms: Vec<(u32, Real)>,
}

impl Restriction {
    fn new(prolong: &[Stencil], coarse: usize) -> Restriction {
        let mut rows: Vec<Vec<(u32, Real)>> = vec![Vec::new(); coarse];
        for (i, p) in prolong.iter().enumerate() {
            for &(c, w) in p {
                rows[c as usize].push((i as u32, w));
            }
        }
        let mut starts = vec![0];
        let mut terms = Vec::with_capacity(4 * prolong.len());
        for row in rows {
            terms.extend(row);
            starts.push(terms.len() as u32);
        }
        Restriction { starts, terms }
    }

    /// `out = Pᵀ fine`.
    #[inline(always)]
    fn apply(&self, fine: &Components, out: &mut Components) {
        let [f0, f1, f2] = fine.parts();
        let [o0, o1, o2] = out.parts_mut();
        for (c, range) in self.starts.windows(2).enumerate() {
            // From zero, as the scatter into a zeroed vector adds.
            let mut sum = [0.0; 3];
            for &(i, w) in &self.terms[range[0] as usize..range[1] as usize] {
                let i = i as usize;
                sum[0] += f0[i] * w;
                sum[1] += f1[i] * w;
                sum[2] += f2[i] * w;
            }
            (o0[c], o1[c], o2[c]) = (sum[0], sum[1], sum[2]);
        }
    }
}

/// The interpolation `P` from a level to the next finer one, row by row. A fine row blends
/// two coarse rows, each first spread to the fine row's length (the values of each fine
/// column's left and right coarse nodes), so that the blend is one elementwise loop instead of
/// a gather per fine node. Each fine node takes the terms of its `Stencil` in their order and
/// with their weights, so that `z` is the same to the bit as a loop over the stencils gives.
#[derive(Clone, Debug, Default)]
struct Prolongation {
    fine_u: usize,
    coarse_u: usize,
    /// Per fine column, the coarse column of its left terms.
    columns: Vec<u32>,
    /// Per fine row, the coarse row of its lower terms.
    rows: Vec<u32>,
    /// The stencils' weights, slot by slot (lower left, lower right, upper left, upper
    /// right), per fine node.
    weights: [Vec<Real>; 4],
    /// Work: per coarse row, its values at each fine column's left, then right, coarse node.
    spread: Vec<Real>,
}

impl Prolongation {
    /// `prolong` (from `grid_weights(coarse, fine)`) laid out by rows and columns.
    fn new(prolong: &[Stencil], fine: &ClothGrid, coarse: &ClothGrid) -> Prolongation {
        let cu = coarse.nu as u32;
        let columns: Vec<u32> = (0..fine.nu).map(|i| prolong[i][0].0 % cu).collect();
        let rows: Vec<u32> = (0..fine.nv)
            .map(|j| prolong[j * fine.nu][0].0 / cu)
            .collect();
        for (k, s) in prolong.iter().enumerate() {
            let base = rows[k / fine.nu] * cu + columns[k % fine.nu];
            assert_eq!(
                s.map(|(node, _)| node),
                [base, base + 1, base + cu, base + cu + 1],
                "bilinear stencils"
            );
        }
        Prolongation {
            fine_u: fine.nu,
            coarse_u: coarse.nu,
            columns,
            rows,
            weights: std::array::from_fn(|slot| prolong.iter().map(|s| s[slot].1).collect()),
            spread: vec![0.0; 2 * coarse.len() / coarse.nu * fine.nu],
        }
    }

    /// `z += P c` on the free components (`masks`).
    #[inline(always)]
    fn apply(&mut self, c: &Components, masks: &[Vec<u64>; 3], z: &mut Components) {
        let (fu, cu) = (self.fine_u, self.coarse_u);
        let [w0, w1, w2, w3] = self.weights.each_ref().map(|w| &w[..]);
        for ((c, m), z) in c.parts().into_iter().zip(masks).zip(z.parts_mut()) {
            for (row, spread) in c.chunks_exact(cu).zip(self.spread.chunks_exact_mut(2 * fu)) {
                let (left, right) = spread.split_at_mut(fu);
                for ((l, r), &col) in left.iter_mut().zip(right).zip(&self.columns) {
                    (*l, *r) = (row[col as usize], row[col as usize + 1]);
                }
            }
            for (j, &row) in self.rows.iter().enumerate() {
                let spread = |r: usize| &self.spread[2 * r * fu..2 * (r + 1) * fu];
                let (lower, upper) = (spread(row as usize), spread(row as usize + 1));
                let fine = j * fu..(j + 1) * fu;
                blend(
                    &mut z[fine.clone()],
                    &m[fine.clone()],
                    [&lower[..fu], &lower[fu..], &upper[..fu], &upper[fu..]],
                    [
                        &w0[fine.clone()],
                        &w1[fine.clone()],
                        &w2[fine.clone()],
                        &w3[fine],
                    ],
                );
            }
        }
    }
}

/// `z[i] += masked(Σₛ c[s][i] w[s][i])`, the sum from zero in slot order, as a sum of `Vec3`s
/// takes its terms.
#[inline(always)]
fn blend(z: &mut [Real], m: &[u64], c: [&[Real]; 4], w: [&[Real]; 4]) {
    let len = z.len();
    let m = &m[..len];
    let [c0, c1, c2, c3] = c.map(|v| &v[..len]);
    let [w0, w1, w2, w3] = w.map(|v| &v[..len]);
    for i in 0..len {
        let mut sum = 0.0;
        sum += c0[i] * w0[i];
        sum += c1[i] * w1[i];
        sum += c2[i] * w2[i];
        sum += c3[i] * w3[i];
        z[i] += masked(sum, m[i]);
    }
}

/// The node that weighs most in a stencil.
fn heaviest(s: &Stencil) -> u32 {
    s.iter()
        .fold(
            (0, -1.0),
            |best, &(i, w)| if w > best.1 { (i, w) } else { best },
        )
        .0
}

/// `term` with each corner moved to its coarse node `lump[corner]`. Corners that land on the
/// same node are merged (their weights add), and the freed slots get weight 0 on other nodes,
/// so that the smoother's diagonal sees each node's whole weight.
fn lumped(term: &AttractionTerm, lump: &[u32]) -> AttractionTerm {
    let mut corners = [u32::MAX; 3];
    let mut weights = [0.0; 3];
    let mut used = 0;
    for (&c, &w) in term.corners.iter().zip(&term.weights) {
        let node = lump[c as usize];
        match corners[..used].iter().position(|&n| n == node) {
            Some(k) => weights[k] += w,
            None => {
                corners[used] = node;
                weights[used] = w;
                used += 1;
            }
        }
    }
    let taken = corners;
    let mut spare = (0..).filter(|n| !taken[..used].contains(n));
    for slot in &mut corners[used..] {
        *slot = spare.next().unwrap_or_default();
    }
    AttractionTerm {
        corners,
        weights,
        block: term.block,
    }
}

/// `z = V r` on the level with `system`, recursing into `coarse`: compiled for AVX2 where the
/// machine has it, which gives the same sum to the bit (lane by lane, no fused multiply-add,
/// as in `stiffness.rs`).
fn vcycle(
    system: &ImplicitSystem,
    r: &Components,
    z: &mut Components,
    t: &mut Components,
    coarse: &mut [Level],
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        unsafe { vcycle_avx2(system, r, z, t, coarse) };
        return;
    }
    vcycle_with(system, r, z, t, coarse, vcycle);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn vcycle_avx2(
    system: &ImplicitSystem,
    r: &Components,
    z: &mut Components,
    t: &mut Components,
    coarse: &mut [Level],
) {
    vcycle_with(system, r, z, t, coarse, |s, r, z, t, c| {
        vcycle_avx2(s, r, z, t, c)
    });
}

/// The V-cycle's body, `recurse` the cycle on the coarse levels.
#[inline(always)]
fn vcycle_with(
    system: &ImplicitSystem,
    r: &Components,
    z: &mut Components,
    t: &mut Components,
    coarse: &mut [Level],
    mut recurse: impl FnMut(
        &ImplicitSystem,
        &Components,
        &mut Components,
        &mut Components,
        &mut [Level],
    ),
) {
    system.smooth_from_zero(r, z);
    match coarse.split_first_mut() {
        Some((level, rest)) => {
            system.residual(r, z, t);
            let Level {
                interpolate,
                restrict,
                system: c_system,
                r: cr,
                z: cz,
                t: ct,
                ..
            } = level;
            restrict.apply(t, cr);
            c_system.filter(cr);
            recurse(c_system, cr, cz, ct, rest);
            interpolate.apply(cz, system.masks(), z);
            system.residual(r, z, t);
            system.smooth(t, z);
        }
        None => {
            for _ in 0..COARSEST_SWEEPS {
                system.residual(r, z, t);
                system.smooth(t, z);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::system::{AttractionTerm, Constraint};
    use super::*;

    /// CG needs a symmetric positive-definite preconditioner: `xᵀ M y = yᵀ M x` and
    /// `xᵀ M x > 0` on the free components, with driven and resting particles filtered.
    #[test]
    fn vcycle_is_symmetric_and_positive() {
        check_vcycle(&[], false);
    }

    /// With ground friction on the fine level and lumped onto the coarse ones.
    #[test]
    fn vcycle_is_symmetric_and_positive_with_friction() {
        check_vcycle(&[], true);
    }

    /// Attractors are lumped onto the coarse levels; the cycle must stay symmetric and
    /// positive with them, strong ones included, and with corners that share a coarse node.
    #[test]
    fn vcycle_is_symmetric_and_positive_with_attractors() {
        let ray = [0.8, -0.3, -0.2, 0.5, -0.4, 0.7];
        let point = [1.0, 0.0, 0.0, 1.0, 0.0, 1.0];
        let terms: Vec<AttractionTerm> = [(3, 1e3, point), (150, 10.0, ray), (200, 1e6, point)]
            .iter()
            .map(|&(i, scale, block)| AttractionTerm {
                corners: [i, i + 1, i + 21],
                weights: [0.2, 0.3, 0.5],
                block: block.map(|v: Real| v * scale * 1e-4),
            })
            .collect();
        check_vcycle(&terms, false);
    }

    /// Lumping keeps an attractor's total weight and gives each coarse node one slot.
    #[test]
    fn lumped_terms_merge_corners_that_share_a_node() {
        let term = AttractionTerm {
            corners: [4, 5, 9],
            weights: [0.2, 0.3, 0.5],
            block: [1.0, 0.0, 0.0, 1.0, 0.0, 1.0],
        };
        let lump: Vec<u32> = (0..12).map(|i| [0, 2, 2, 7][i % 4]).collect();
        // Corner 4 lands on node 0, corners 5 and 9 on node 2.
        let t = lumped(&term, &lump);
        assert_eq!(t.corners[..2], [0, 2]);
        assert_eq!(t.weights, [0.2, 0.8, 0.0]);
        assert!(t.corners[2] != 0 && t.corners[2] != 2);
        assert_eq!(t.block, term.block);
    }

    fn check_vcycle(attraction: &[AttractionTerm], friction: bool) {
        let grid = ClothGrid::new(20, 17, 1.0, 0.8);
        let fabric = Fabric::default();
        let springs = SpringSet::new(&grid, &fabric);
        let mass: Vec<Real> = grid.particle_areas().iter().map(|a| a * 0.2).collect();
        // A wavy, partly stretched cloth, so that springs point every way.
        let x: Vec<Vec3> = grid
            .flat_positions(&Default::default())
            .iter()
            .map(|p| Vec3::new(p.x * 1.05, 0.1 * libm::sin(7.0 * p.x) * p.z, p.z))
            .collect();
        let mut system = ImplicitSystem::default();
        system.linearise(&springs, &mass, &x, 0.01, 0.1);
        system.attraction.extend_from_slice(attraction);
        system.build_preconditioner(&springs);
        system.constraint = (0..grid.len())
            .map(|i| match i % 7 {
                0 => Constraint::Ground,
                _ if i == 5 => Constraint::Fixed,
                _ => Constraint::Free,
            })
            .collect();
        let mut mg = Multigrid::new(&grid, &fabric);
        assert!(!mg.is_empty());
        mg.linearise(&x, 0.01, 0.1, &system.attraction);
        if friction {
            system.set_friction((0..grid.len()).map(|i| if i % 7 == 0 { 0.05 } else { 0.0 }));
            mg.set_friction(&system.friction);
        }
        mg.set_constraints(&mut system);
        let vector = |seed: Real| -> Vec<Vec3> {
            (0..grid.len())
                .map(|i| {
                    let t = i as Real + seed;
                    Vec3::new(libm::sin(1.3 * t), libm::cos(0.7 * t), libm::sin(2.9 * t))
                })
                .zip(&system.constraint)
                .map(|(v, k)| k.filter(v))
                .collect()
        };
        let (a, b) = (vector(0.0), vector(0.4));
        let mut precondition = |r: &[Vec3]| -> Vec<Vec3> {
            let (mut rc, mut zc) = (Components::default(), Components::default());
            rc.copy_from_vec3s(r);
            zc.zeros(r.len());
            mg.precondition(&system, &rc, &mut zc);
            let mut z = vec![Vec3::zeros(); r.len()];
            zc.write_vec3s(&mut z);
            z
        };
        let (ma, mb) = (precondition(&a), precondition(&b));
        let dot = |u: &[Vec3], v: &[Vec3]| -> Real { u.iter().zip(v).map(|(p, q)| p.dot(q)).sum() };
        let (bma, amb) = (dot(&b, &ma), dot(&a, &mb));
        assert!(
            (bma - amb).abs() <= 1e-10 * bma.abs().max(amb.abs()),
            "bᵀMa = {bma}, aᵀMb = {amb}"
        );
        assert!(dot(&a, &ma) > 0.0 && dot(&b, &mb) > 0.0);
        // Constrained components stay untouched.
        assert!(ma
            .iter()
            .zip(&system.constraint)
            .all(|(v, k)| k.filter(*v) == *v));
    }

    /// Every coarse level carries the whole friction of the level above (the interpolation
    /// weights of each finer node sum to one), and a cloth resting on the ground with friction
    /// solves in fewer iterations with it than without.
    #[test]
    fn coarse_levels_carry_the_ground_friction() {
        let grid = ClothGrid::new(24, 24, 1.0, 1.0);
        let fabric = Fabric {
            stretch: 800.0,
            ..Fabric::default()
        };
        let springs = SpringSet::new(&grid, &fabric);
        let mass: Vec<Real> = grid.particle_areas().iter().map(|a| a * 0.2).collect();
        let x = grid.flat_positions(&Default::default());
        let n = grid.len();
        // Resting everywhere, sticking hardest near the middle; one corner held.
        let friction: Vec<Real> = (0..n)
            .map(|i| {
                let (u, v) = ((i % 24) as Real / 23.0, (i / 24) as Real / 23.0);
                0.05 * (1.0 - (u - 0.5).abs()) * (1.0 - (v - 0.5).abs())
            })
            .collect();
        let solve = |lumped: bool| -> (u32, Vec<Real>) {
            let mut system = ImplicitSystem::default();
            system.linearise(&springs, &mass, &x, 0.01, 0.1);
            system.build_preconditioner(&springs);
            system.constraint = (0..n)
                .map(|i| {
                    if i == 0 {
                        Constraint::Fixed
                    } else {
                        Constraint::Ground
                    }
                })
                .collect();
            system.set_friction(friction.iter().copied());
            let mut mg = Multigrid::new(&grid, &fabric);
            mg.linearise(&x, 0.01, 0.1, &[]);
            if lumped {
                mg.set_friction(&system.friction);
            }
            mg.set_constraints(&mut system);
            let sums = mg
                .levels
                .iter()
                .map(|l| l.system.friction.iter().sum())
                .collect();
            let b: Vec<Vec3> = (0..n)
                .map(|i| {
                    let t = i as Real;
                    Vec3::new(libm::sin(1.3 * t), 0.0, libm::cos(2.9 * t)) * 1e-4
                })
                .collect();
            let mut dv = vec![Vec3::zeros(); n];
            let stats = system.solve(&mut mg, &b, &mut dv, 1e-8, 500, &mut Default::default());
            assert!(stats.converged, "lumped {lumped}");
            (stats.iterations, sums)
        };
        let (with, sums) = solve(true);
        let (without, _) = solve(false);
        let total: Real = friction.iter().sum();
        assert_eq!(sums.len(), 3, "24 → 12 → 6 → 3");
        for s in sums {
            assert!((s - total).abs() <= 1e-12 * total, "{s} vs {total}");
        }
        assert!(with < without, "{with} iterations with, {without} without");
    }

    #[test]
    fn line_weights_interpolate_linearly() {
        for (from, to) in [(10, 20), (20, 10), (5, 3), (3, 5)] {
            for (t, w) in line_weights(from, to).iter().enumerate() {
                let s: Real = w.iter().map(|&(i, a)| i as Real * a).sum();
                let expected = t as Real * (from - 1) as Real / (to - 1) as Real;
                assert!((s - expected).abs() < 1e-12, "{from}->{to} at {t}: {s}");
                assert!((w[0].1 + w[1].1 - 1.0).abs() < 1e-12);
            }
        }
    }

    /// The row-by-row prolongation gives the bits of a loop over the fine nodes' stencils,
    /// for the coarsenings a V-cycle makes of grids from 12 to 80 a side, square or not, with
    /// constrained components and signed zeros.
    #[test]
    fn prolongation_by_rows_matches_the_stencil_loop_bit_for_bit() {
        for (nu, nv) in [(20, 20), (12, 17), (40, 40), (80, 80), (9, 5), (5, 5)] {
            let fine = ClothGrid::new(nu, nv, 1.0, 0.8);
            let coarse = ClothGrid::new(nu.div_ceil(2), nv.div_ceil(2), 1.0, 0.8);
            let prolong = grid_weights(&coarse, &fine);
            let mut rows = Prolongation::new(&prolong, &fine, &coarse);
            let mut c = Components::default();
            c.zeros(coarse.len());
            for (k, part) in c.parts_mut().into_iter().enumerate() {
                for (i, v) in part.iter_mut().enumerate() {
                    *v = if i % 6 == k {
                        -0.0
                    } else {
                        libm::sin((3 * i + k) as Real)
                    };
                }
            }
            let masks: [Vec<u64>; 3] = std::array::from_fn(|k| {
                (0..fine.len())
                    .map(|i| if (i + k) % 7 == 0 { 0 } else { u64::MAX })
                    .collect()
            });
            let mut expected = Components::default();
            expected.zeros(fine.len());
            for (k, part) in expected.parts_mut().into_iter().enumerate() {
                for (i, v) in part.iter_mut().enumerate() {
                    *v = if i % 5 == 0 {
                        -0.0
                    } else {
                        libm::cos((i + k) as Real)
                    };
                }
            }
            let mut got = expected.clone();
            let [c0, c1, c2] = c.parts();
            let [z0, z1, z2] = expected.parts_mut();
            for (i, p) in prolong.iter().enumerate() {
                let mut sum = [0.0; 3];
                for &(k, w) in p {
                    let k = k as usize;
                    sum[0] += c0[k] * w;
                    sum[1] += c1[k] * w;
                    sum[2] += c2[k] * w;
                }
                z0[i] += masked(sum[0], masks[0][i]);
                z1[i] += masked(sum[1], masks[1][i]);
                z2[i] += masked(sum[2], masks[2][i]);
            }
            rows.apply(&c, &masks, &mut got);
            let bits = |v: &Components| -> Vec<u64> {
                v.0.iter().flatten().map(|x| x.to_bits()).collect()
            };
            assert_eq!(bits(&got), bits(&expected), "{nu}x{nv}");
        }
    }
}
