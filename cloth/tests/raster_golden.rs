//! A bent cloth seen through a distorted camera, rasterised and compared with ASCII art in
//! `golden/`. Run with `CLOTHFIT_BLESS=1` to rewrite the golden file after an intended change,
//! then inspect the diff by eye.

use std::path::PathBuf;

use clothfit_cloth::camera::Camera;
use clothfit_cloth::math::{Mat3, Real, Vec3};
use clothfit_cloth::model::{ClothGrid, Pose};
use clothfit_cloth::raster::SilhouetteRenderer;

/// A 1 m, 6 × 6 cloth: one half lifted into an arch, the far edge curled up, the sides wavy.
fn bent_cloth() -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let grid = ClothGrid::new(6, 6, 1.0, 1.0);
    let mut positions = grid.flat_positions(&Pose::default());
    for (i, p) in positions.iter_mut().enumerate() {
        let (u, v) = grid.uv(i);
        p.y = 0.35 * libm::sin(std::f64::consts::PI * u) * (1.0 - v) + 0.3 * v * v * v;
        p.x += 0.08 * libm::sin(2.0 * std::f64::consts::PI * v);
    }
    (positions, grid.triangles())
}

fn camera() -> Camera {
    let k = Mat3::new(80.0, 0.0, 47.5, 0.0, 80.0, 35.5, 0.0, 0.0, 1.0);
    let dist = [-0.28, 0.09, 0.003, -0.002, -0.015];
    let eye = Vec3::new(1.4, 1.3, -1.1);
    Camera::look_at(
        k,
        dist,
        &eye,
        &Vec3::new(0.5, 0.15, 0.5),
        &Vec3::y(),
        96,
        72,
    )
    .expect("valid camera")
}

#[test]
fn bent_cloth_through_a_distorted_camera() {
    let (positions, triangles) = bent_cloth();
    let cam = camera();
    let mut renderer = SilhouetteRenderer::new();
    let (mask, bbox) = renderer.render(&cam, &positions, &triangles);
    assert_eq!(bbox, mask.bounding_box());
    let got = mask.to_ascii();

    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/raster_bent_grid.txt");
    if std::env::var_os("CLOTHFIT_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&path, &got).expect("golden file is writable");
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; run with CLOTHFIT_BLESS=1 to create it",
            path.display()
        )
    });
    if got != want {
        let differing = got
            .chars()
            .zip(want.chars())
            .filter(|(a, b)| a != b)
            .count();
        panic!(
            "silhouette differs from {} in {differing} pixels; got:\n{got}",
            path.display()
        );
    }
    let area = got.chars().filter(|&c| c == '#').count() as Real;
    assert!(
        area > 0.1 * 96.0 * 72.0,
        "silhouette too small to be a useful golden: {area} px"
    );
}
