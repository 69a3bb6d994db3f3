//! Fields of 3-vectors stored by component (x, y and z in separate arrays), the layout of the
//! implicit solve: every loop over one is a plain elementwise loop the compiler vectorises,
//! where one over `Vec3`s gathers and scatters across lanes.

use crate::math::{Real, Vec3};

/// One 3-vector per particle, by component.
#[derive(Clone, Debug, Default)]
pub(crate) struct Components(pub [Vec<Real>; 3]);

impl Components {
    pub fn len(&self) -> usize {
        self.0[0].len()
    }

    /// `n` zero vectors, reusing the arrays.
    pub fn zeros(&mut self, n: usize) {
        for c in &mut self.0 {
            c.clear();
            c.resize(n, 0.0);
        }
    }

    /// Sets the field to `v`.
    pub fn copy_from_vec3s(&mut self, v: &[Vec3]) {
        let [x, y, z] = &mut self.0;
        for (c, k) in [&mut *x, &mut *y, &mut *z].into_iter().zip(0..) {
            c.clear();
            c.extend(v.iter().map(|p| p[k]));
        }
    }

    /// Writes the field into `out`.
    pub fn write_vec3s(&self, out: &mut [Vec3]) {
        let [x, y, z] = &self.0;
        for (o, ((x, y), z)) in out.iter_mut().zip(x.iter().zip(y).zip(z)) {
            *o = Vec3::new(*x, *y, *z);
        }
    }

    pub fn parts(&self) -> [&[Real]; 3] {
        self.0.each_ref().map(|c| &c[..])
    }

    pub fn parts_mut(&mut self) -> [&mut [Real]; 3] {
        self.0.each_mut().map(|c| &mut c[..])
    }

    /// The vector of particle `i`.
    pub fn at(&self, i: usize) -> Vec3 {
        Vec3::new(self.0[0][i], self.0[1][i], self.0[2][i])
    }

    /// Adds `v` to the vector of particle `i`.
    pub fn add_at(&mut self, i: usize, v: Vec3) {
        for (c, k) in self.0.iter_mut().zip(0..) {
            c[i] += v[k];
        }
    }
}

/// `aᵢ · bᵢ` for every particle, in the order `Vec3::dot` takes its terms.
pub(crate) fn dot_terms<'a>(
    a: &'a Components,
    b: &'a Components,
) -> impl Iterator<Item = Real> + 'a {
    let ([ax, ay, az], [bx, by, bz]) = (a.parts(), b.parts());
    let n = ax.len();
    let (ay, az, bx, by, bz) = (&ay[..n], &az[..n], &bx[..n], &by[..n], &bz[..n]);
    (0..n).map(move |i| ax[i] * bx[i] + ay[i] * by[i] + az[i] * bz[i])
}

/// `Σᵢ aᵢ · bᵢ`, summed as the same sum over `Vec3`s.
pub(crate) fn dot(a: &Components, b: &Components) -> Real {
    dot_terms(a, b).sum()
}

/// Sums from `0.0`, left to right, as a running `+=` does (`Iterator::sum` starts from
/// `-0.0`, which gives another zero's sign).
pub(crate) fn sum_from_zero(terms: impl Iterator<Item = Real>) -> Real {
    terms.fold(0.0, |s, t| s + t)
}

/// Per component, a bit mask that keeps (all ones) or zeroes (all zeros) a particle's
/// component: a constraint filter as one `and`, vectorised, giving exactly `+0.0` where it
/// zeroes.
#[derive(Clone, Debug, Default)]
pub(crate) struct Masks(pub [Vec<u64>; 3]);

/// Keeps `v` where `mask` is all ones, `+0.0` where it is zero.
#[inline(always)]
pub(crate) fn masked(v: Real, mask: u64) -> Real {
    Real::from_bits(v.to_bits() & mask)
}
