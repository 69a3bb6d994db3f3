//! Accuracy of a fit against a synthetic scene's truth, shared by `fit` and `bench fit`.

use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::ClothGrid;

/// Distance of every fitted driven point from the true one, over the frames both cover, m.
pub fn driven_errors(found: &[Vec<Vec3>], truth: &[Vec<Vec3>]) -> Vec<f64> {
    found
        .iter()
        .zip(truth)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).norm()))
        .collect()
}

/// Mean distance of a frame's fitted vertices from the true surface, m. The grids may differ:
/// each fitted vertex is compared with the true surface at the same (u, v).
pub fn vertex_error(
    grid: &ClothGrid,
    found: &[Vec3],
    truth_grid: &ClothGrid,
    truth: &[Vec3],
) -> f64 {
    let total: f64 = found
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let (u, v) = grid.uv(k);
            (p - sample(truth_grid, truth, u, v)).norm()
        })
        .sum();
    total / found.len().max(1) as f64
}

/// Mean of `values`; 0 when empty.
pub fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len().max(1) as f64
}

/// Relative error of `found` against `truth`, %.
pub fn percent_error(found: f64, truth: f64) -> f64 {
    100.0 * (found / truth - 1.0)
}

/// The surface at texture coordinates (u, v): bilinear in its grid, exact at the nodes.
fn sample(grid: &ClothGrid, positions: &[Vec3], u: f64, v: f64) -> Vec3 {
    let fu = u.clamp(0.0, 1.0) * (grid.nu - 1) as f64;
    let fv = v.clamp(0.0, 1.0) * (grid.nv - 1) as f64;
    let (i, j) = (
        (fu as usize).min(grid.nu - 2),
        (fv as usize).min(grid.nv - 2),
    );
    let (a, b) = (fu - i as f64, fv - j as f64);
    let at = |i, j| positions[grid.index(i, j)];
    at(i, j) * ((1.0 - a) * (1.0 - b))
        + at(i + 1, j) * (a * (1.0 - b))
        + at(i, j + 1) * ((1.0 - a) * b)
        + at(i + 1, j + 1) * (a * b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_surface_on_another_grid_has_no_vertex_error() {
        let (fine, coarse) = (
            ClothGrid::new(9, 9, 1.0, 1.0),
            ClothGrid::new(5, 5, 1.0, 1.0),
        );
        // A surface bilinear in (u, v) is represented exactly on both grids.
        let surface = |g: &ClothGrid| -> Vec<Vec3> {
            (0..g.len())
                .map(|k| g.uv(k))
                .map(|(u, v)| Vec3::new(u, 0.3 * u * v, v))
                .collect()
        };
        let err = vertex_error(&coarse, &surface(&coarse), &fine, &surface(&fine));
        assert!(err < 1e-12, "error {err}");
        let shifted: Vec<Vec3> = surface(&coarse)
            .iter()
            .map(|p| p + Vec3::new(0.0, 0.01, 0.0))
            .collect();
        assert!((vertex_error(&coarse, &shifted, &fine, &surface(&fine)) - 0.01).abs() < 1e-12);
    }
}
