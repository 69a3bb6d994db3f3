use crate::math::{Real, Vec3};
use crate::model::{ClothGrid, Fabric};

/// The elastic elements of a grid cloth, with per-element constants derived from the physical
/// fabric parameters so that behaviour does not depend on the grid resolution.
///
/// - Stretch and shear are springs with energy `½ k (l − L)²`.
/// - Bending is a three-particle stencil along each grid line with energy `½ k |x_a − 2 x_b + x_c|²`:
///   the discrete curvature of a line that is straight at rest. Its force is linear in the
///   positions, so its Jacobian is constant and exact in the implicit solve, and unlike a spring
///   that skips one particle it resists small bends (a skip spring's length changes only to second
///   order in the bend angle).
#[derive(Clone, Debug)]
pub struct SpringSet {
    /// Particle pairs of the stretch and shear springs: first along u, row by row (`nv` rows of
    /// `nu − 1`), then along v, column by column (`nu` columns of `nv − 1`), then per cell, row
    /// by row, its diagonals `(i, j)–(i+1, j+1)` and `(i+1, j)–(i, j+1)`.
    /// `StiffnessColumns::fill` relies on this order.
    pub(crate) pairs: Vec<[u32; 2]>,
    /// Rest lengths, m.
    pub(crate) rest: Vec<Real>,
    /// Spring constants, N/m.
    pub(crate) stiffness: Vec<Real>,
    /// Number of leading springs in `pairs` that are structural (stretch); the rest are shear.
    pub(crate) structural: usize,
    /// Bending stencils `(a, b, c)` along grid lines, b in the middle: first along u, row by
    /// row (`nv` rows of `nu − 2`), then along v, column by column (`nu` columns of `nv − 2`).
    /// `StiffnessColumns::fill` relies on this order.
    pub(crate) bends: Vec<[u32; 3]>,
    /// The grid's particles along u and v.
    pub(crate) nu: usize,
    pub(crate) nv: usize,
    /// Bending stencil constants, N/m.
    pub(crate) bend_stiffness: Vec<Real>,
}

impl SpringSet {
    /// Builds the springs of `grid` for `fabric`.
    pub fn new(grid: &ClothGrid, fabric: &Fabric) -> SpringSet {
        let (nu, nv) = (grid.nu, grid.nv);
        let (hu, hv) = grid.spacing();
        // A line of springs on the border stands for a strip half as wide as an interior one.
        let width_u = |j: usize| if j == 0 || j == nv - 1 { 0.5 * hv } else { hv };
        let width_v = |i: usize| if i == 0 || i == nu - 1 { 0.5 * hu } else { hu };
        let mut s = SpringSet {
            pairs: Vec::new(),
            rest: Vec::new(),
            stiffness: Vec::new(),
            structural: 0,
            bends: Vec::new(),
            bend_stiffness: Vec::new(),
            nu,
            nv,
        };
        let idx = |i: usize, j: usize| grid.index(i, j) as u32;
        for j in 0..nv {
            for i in 0..nu - 1 {
                s.push_spring(
                    idx(i, j),
                    idx(i + 1, j),
                    hu,
                    fabric.stretch * width_u(j) / hu,
                );
            }
        }
        for i in 0..nu {
            for j in 0..nv - 1 {
                s.push_spring(
                    idx(i, j),
                    idx(i, j + 1),
                    hv,
                    fabric.stretch * width_v(i) / hv,
                );
            }
        }
        s.structural = s.pairs.len();
        // Two crossed diagonals per cell under a shear strain γ store ¼ k L² γ², so
        // k = 2 G A / L² matches the continuum energy ½ G γ² A.
        let diag = (hu * hu + hv * hv).sqrt();
        let k_shear = 2.0 * fabric.shear * hu * hv / (diag * diag);
        for j in 0..nv - 1 {
            for i in 0..nu - 1 {
                s.push_spring(idx(i, j), idx(i + 1, j + 1), diag, k_shear);
                s.push_spring(idx(i + 1, j), idx(i, j + 1), diag, k_shear);
            }
        }
        // Curvature κ ≈ |Δ²x| / h² over an area h·w gives ½ B κ² h w = ½ (B w / h³) |Δ²x|².
        // A line of n particles has n − 2 stencils for its n − 1 segments; each stencil stands
        // for (n − 1)/(n − 2) segments so that a uniform bend stores the same energy at any n.
        let cover = |n: usize| (n - 1) as Real / (n - 2).max(1) as Real;
        for j in 0..nv {
            for i in 1..nu - 1 {
                s.bends.push([idx(i - 1, j), idx(i, j), idx(i + 1, j)]);
                s.bend_stiffness
                    .push(fabric.bend * width_u(j) * cover(nu) / (hu * hu * hu));
            }
        }
        for i in 0..nu {
            for j in 1..nv - 1 {
                s.bends.push([idx(i, j - 1), idx(i, j), idx(i, j + 1)]);
                s.bend_stiffness
                    .push(fabric.bend * width_v(i) * cover(nv) / (hv * hv * hv));
            }
        }
        s
    }

    fn push_spring(&mut self, a: u32, b: u32, rest: Real, k: Real) {
        self.pairs.push([a, b]);
        self.rest.push(rest);
        self.stiffness.push(k);
    }

    /// The index in `pairs` of the spring joining particles `a` and `b`: grid neighbours
    /// along u, along v or across a cell. `None` for any other two particles.
    pub(crate) fn edge(&self, a: u32, b: u32) -> Option<usize> {
        let (nu, nv) = (self.nu, self.nv);
        let (a, b) = (a.min(b) as usize, a.max(b) as usize);
        let ((ia, ja), (ib, jb)) = ((a % nu, a / nu), (b % nu, b / nu));
        if jb >= nv {
            return None;
        }
        let along_v = nv * (nu - 1);
        let diagonals = along_v + nu * (nv - 1);
        match (jb - ja, ib as isize - ia as isize) {
            (0, 1) => Some(ja * (nu - 1) + ia),
            (1, 0) => Some(along_v + ia * (nv - 1) + ja),
            (1, 1) => Some(diagonals + 2 * (ja * (nu - 1) + ia)),
            (1, -1) => Some(diagonals + 2 * (ja * (nu - 1) + ib) + 1),
            _ => None,
        }
    }

    /// Number of stretch and shear springs.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// True when there are no springs (never for a valid grid).
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// Largest strain `|l / L − 1|` over the structural springs.
    pub fn max_structural_strain(&self, x: &[Vec3]) -> Real {
        self.pairs[..self.structural]
            .iter()
            .zip(&self.rest)
            .map(|(&[a, b], &l0)| ((x[a as usize] - x[b as usize]).norm() / l0 - 1.0).abs())
            .fold(0.0, Real::max)
    }

    /// Elastic potential energy of positions `x`, J.
    pub fn energy(&self, x: &[Vec3]) -> Real {
        let springs: Real = self
            .pairs
            .iter()
            .zip(self.rest.iter().zip(&self.stiffness))
            .map(|(&[a, b], (&l0, &k))| {
                let dl = (x[a as usize] - x[b as usize]).norm() - l0;
                0.5 * k * dl * dl
            })
            .sum();
        springs + self.bend_energy(x)
    }

    /// Bending energy of positions `x` alone, J.
    pub fn bend_energy(&self, x: &[Vec3]) -> Real {
        self.bends
            .iter()
            .zip(&self.bend_stiffness)
            .map(|(&[a, b, c], &k)| {
                0.5 * k * (x[a as usize] - 2.0 * x[b as usize] + x[c as usize]).norm_squared()
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_finds_every_spring_and_nothing_else() {
        let grid = ClothGrid::new(5, 4, 1.0, 0.8);
        let springs = SpringSet::new(&grid, &Fabric::default());
        for (k, &[a, b]) in springs.pairs.iter().enumerate() {
            assert_eq!(springs.edge(a, b), Some(k), "{a}-{b}");
            assert_eq!(springs.edge(b, a), Some(k), "{b}-{a}");
        }
        let n = grid.len() as u32;
        let joined = (0..n)
            .flat_map(|a| (0..n).map(move |b| (a, b)))
            .filter(|&(a, b)| springs.edge(a, b).is_some())
            .count();
        assert_eq!(joined, 2 * springs.len());
    }

    /// Stretching a cloth uniformly by a strain ε stores ½ E ε² per unit area whatever the
    /// resolution (with shear off, only the structural springs along u act).
    #[test]
    fn stretch_energy_is_resolution_independent() {
        let fabric = Fabric {
            shear: 0.0,
            bend: 0.0,
            ..Fabric::default()
        };
        let eps = 0.01;
        let energies: Vec<Real> = [5, 10, 40]
            .into_iter()
            .map(|n| {
                let grid = ClothGrid::new(n, n, 1.0, 0.5);
                let mut x = grid.flat_positions(&Default::default());
                x.iter_mut().for_each(|p| p.x *= 1.0 + eps);
                SpringSet::new(&grid, &fabric).energy(&x)
            })
            .collect();
        let expected = 0.5 * fabric.stretch * eps * eps * 0.5;
        for e in &energies {
            assert!(
                (e / expected - 1.0).abs() < 1e-9,
                "energy {e} vs {expected}"
            );
        }
    }

    /// Rolling the cloth onto a cylinder of radius R stores ½ B / R² per unit area.
    #[test]
    fn bend_energy_converges_to_the_continuum_value() {
        let fabric = Fabric {
            stretch: 1.0,
            shear: 0.0,
            ..Fabric::default()
        };
        let radius = 0.5;
        let area = 1.0 * 0.5;
        let expected = 0.5 * fabric.bend / (radius * radius) * area;
        for n in [10, 20, 40] {
            let grid = ClothGrid::new(n, n, 1.0, 0.5);
            let x: Vec<Vec3> = grid
                .flat_positions(&Default::default())
                .iter()
                .map(|p| {
                    let a = p.x / radius;
                    Vec3::new(radius * libm::sin(a), radius * (1.0 - libm::cos(a)), p.z)
                })
                .collect();
            let bend = SpringSet::new(&grid, &fabric).bend_energy(&x);
            assert!(
                (bend / expected - 1.0).abs() < 0.01,
                "n={n}: {bend} vs {expected}"
            );
        }
    }
}
