use serde::{Deserialize, Serialize};

use crate::math::{Real, Vec3};

/// Where the flat cloth lies at frame 0: corner (u=0, v=0) at `origin` (on the ground, y = 0),
/// the u axis rotated by `yaw_deg` about +y.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub origin: [Real; 3],
    pub yaw_deg: Real,
}

impl Default for Pose {
    fn default() -> Self {
        Pose {
            origin: [0.0; 3],
            yaw_deg: 0.0,
        }
    }
}

impl Pose {
    /// World direction of the cloth's u axis.
    pub fn u_axis(&self) -> Vec3 {
        let (s, c) = libm::sincos(self.yaw_deg.to_radians());
        Vec3::new(c, 0.0, -s)
    }

    /// World direction of the cloth's v axis.
    pub fn v_axis(&self) -> Vec3 {
        let (s, c) = libm::sincos(self.yaw_deg.to_radians());
        Vec3::new(s, 0.0, c)
    }
}

/// A regular `nu × nv` particle grid over a `width × height` rectangle, triangulated.
/// Particle `(i, j)` (i along u, j along v) has index `j * nu + i`.
#[derive(Clone, Debug, PartialEq)]
pub struct ClothGrid {
    pub nu: usize,
    pub nv: usize,
    pub width: Real,
    pub height: Real,
}

impl ClothGrid {
    /// A grid of `nu × nv` particles (each at least 2) over `width × height` metres (each > 0).
    pub fn new(nu: usize, nv: usize, width: Real, height: Real) -> ClothGrid {
        assert!(nu >= 2 && nv >= 2, "grid needs at least 2×2 particles");
        assert!(width > 0.0 && height > 0.0, "grid needs a positive size");
        ClothGrid {
            nu,
            nv,
            width,
            height,
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.nu * self.nv
    }

    /// Always false: a grid has at least 4 particles.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Index of particle `(i, j)`.
    pub fn index(&self, i: usize, j: usize) -> usize {
        j * self.nu + i
    }

    /// Particle spacing along u and v, metres.
    pub fn spacing(&self) -> (Real, Real) {
        (
            self.width / (self.nu - 1) as Real,
            self.height / (self.nv - 1) as Real,
        )
    }

    /// Texture coordinates `(u, v)` in [0, 1]² of particle `index`.
    pub fn uv(&self, index: usize) -> (Real, Real) {
        let (i, j) = (index % self.nu, index / self.nu);
        (
            i as Real / (self.nu - 1) as Real,
            j as Real / (self.nv - 1) as Real,
        )
    }

    /// Every particle's [`uv`](Self::uv), in index order: the texture coordinates of the mesh.
    pub fn uvs(&self) -> Vec<(Real, Real)> {
        (0..self.len()).map(|i| self.uv(i)).collect()
    }

    /// Particle positions of the flat cloth in `pose`.
    pub fn flat_positions(&self, pose: &Pose) -> Vec<Vec3> {
        let origin = Vec3::from(pose.origin);
        let (du, dv) = self.spacing();
        let (ua, va) = (pose.u_axis(), pose.v_axis());
        (0..self.len())
            .map(|k| {
                let (i, j) = (k % self.nu, k / self.nu);
                origin + ua * (i as Real * du) + va * (j as Real * dv)
            })
            .collect()
    }

    /// Area each particle stands for (its Voronoi cell on the flat grid), m². Sums to width × height.
    pub fn particle_areas(&self) -> Vec<Real> {
        let (du, dv) = self.spacing();
        (0..self.len())
            .map(|k| {
                let (i, j) = (k % self.nu, k / self.nu);
                let fu = if i == 0 || i == self.nu - 1 { 0.5 } else { 1.0 };
                let fv = if j == 0 || j == self.nv - 1 { 0.5 } else { 1.0 };
                fu * fv * du * dv
            })
            .collect()
    }

    /// The triangle of [`triangles`](ClothGrid::triangles) holding the material point `(u, v)`
    /// (metres from the (0, 0) corner along u and v), and its barycentric weights there; `None`
    /// off the cloth.
    pub fn locate(&self, u: Real, v: Real) -> Option<([u32; 3], [Real; 3])> {
        let (du, dv) = self.spacing();
        let (s, t) = (u / du, v / dv);
        let (last_i, last_j) = ((self.nu - 2) as Real, (self.nv - 2) as Real);
        // A point on the far edges belongs to the last cell.
        if !(s >= 0.0 && t >= 0.0 && s <= last_i + 1.0 && t <= last_j + 1.0) {
            return None;
        }
        let (i, j) = (s.floor().min(last_i), t.floor().min(last_j));
        let (fu, fv) = (s - i, t - j);
        let (i, j) = (i as usize, j as usize);
        let a = self.index(i, j) as u32;
        let b = self.index(i + 1, j) as u32;
        let c = self.index(i + 1, j + 1) as u32;
        let d = self.index(i, j + 1) as u32;
        Some(if fu >= fv {
            ([a, c, b], [1.0 - fu, fv, fu - fv])
        } else {
            ([a, d, c], [1.0 - fv, fv - fu, fu])
        })
    }

    /// Triangles as particle-index triples, two per cell, split along the (i, j)–(i+1, j+1)
    /// diagonal, wound counter-clockwise seen from +y when the cloth lies flat and unrotated.
    pub fn triangles(&self) -> Vec<[u32; 3]> {
        let mut tris = Vec::with_capacity(2 * (self.nu - 1) * (self.nv - 1));
        for j in 0..self.nv - 1 {
            for i in 0..self.nu - 1 {
                let a = self.index(i, j) as u32;
                let b = self.index(i + 1, j) as u32;
                let c = self.index(i + 1, j + 1) as u32;
                let d = self.index(i, j + 1) as u32;
                tris.push([a, c, b]);
                tris.push([a, d, c]);
            }
        }
        tris
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn areas_sum_to_the_rectangle() {
        let g = ClothGrid::new(7, 5, 1.2, 0.8);
        let total: Real = g.particle_areas().iter().sum();
        assert!((total - 1.2 * 0.8).abs() < 1e-12, "total area {total}");
    }

    #[test]
    fn yawed_pose_keeps_the_cloth_on_the_ground_and_its_size() {
        let g = ClothGrid::new(3, 3, 1.0, 2.0);
        let pose = Pose {
            origin: [0.5, 0.0, -0.3],
            yaw_deg: 30.0,
        };
        let p = g.flat_positions(&pose);
        assert!(p.iter().all(|x| x.y.abs() < 1e-15));
        let far = p[g.index(2, 2)] - p[0];
        assert!((far.norm() - (1.0f64 + 4.0).sqrt()).abs() < 1e-12);
        assert!(((p[g.index(2, 0)] - p[0]).norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn located_points_interpolate_back_to_themselves() {
        let grid = ClothGrid::new(5, 4, 1.2, 0.9);
        let pose = Pose {
            origin: [0.3, 0.0, -0.2],
            yaw_deg: 30.0,
        };
        let x = grid.flat_positions(&pose);
        let tris = grid.triangles();
        for &(u, v) in &[
            (0.0, 0.0),
            (0.31, 0.07),
            (0.05, 0.6),
            (1.2, 0.9),
            (0.6, 0.3),
        ] {
            let (tri, w) = grid.locate(u, v).expect("on the cloth");
            assert!(tris.contains(&tri), "{tri:?} is a mesh triangle");
            assert!(w.iter().all(|&w| w >= -1e-12) && (w.iter().sum::<Real>() - 1.0).abs() < 1e-12);
            let p: Vec3 = (0..3).map(|k| x[tri[k] as usize] * w[k]).sum();
            let expected = Vec3::from(pose.origin) + pose.u_axis() * u + pose.v_axis() * v;
            assert!(
                (p - expected).norm() < 1e-12,
                "({u}, {v}): {p} vs {expected}"
            );
        }
        assert_eq!(grid.locate(-0.01, 0.5), None);
        assert_eq!(grid.locate(0.5, 0.91), None);
        assert_eq!(grid.locate(Real::NAN, 0.5), None);
    }

    #[test]
    fn triangles_cover_every_cell_twice() {
        let g = ClothGrid::new(4, 3, 1.0, 1.0);
        assert_eq!(g.triangles().len(), 2 * 3 * 2);
    }
}
