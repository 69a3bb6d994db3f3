//! `Camera::project` against pixels computed by OpenCV's `cv2.projectPoints`
//! (see `fixtures/gen_projection_reference.py` for how the reference was made).

use clothfit_cloth::camera::Camera;
use clothfit_cloth::math::{Mat3, Real, Vec3};
use serde::Deserialize;

/// Largest accepted difference from OpenCV, pixels.
const TOLERANCE_PX: Real = 1e-6;

#[derive(Deserialize)]
struct Reference {
    opencv_version: String,
    cameras: Vec<ReferenceCamera>,
}

#[derive(Deserialize)]
struct ReferenceCamera {
    name: String,
    k: [[Real; 3]; 3],
    dist: [Real; 5],
    r: [[Real; 3]; 3],
    t: [Real; 3],
    width: u32,
    height: u32,
    points: Vec<[Real; 3]>,
    pixels: Vec<[Real; 2]>,
}

fn mat3(rows: &[[Real; 3]; 3]) -> Mat3 {
    Mat3::from_fn(|i, j| rows[i][j])
}

#[test]
fn projection_matches_opencv() {
    let text = include_str!("fixtures/projection_reference.json");
    let reference: Reference = serde_json::from_str(text).expect("fixture parses");
    assert!(!reference.cameras.is_empty());
    let mut worst = (0.0, String::new());
    let mut checked = 0;
    for rc in &reference.cameras {
        let cam = Camera::new(
            mat3(&rc.k),
            rc.dist,
            mat3(&rc.r),
            Vec3::from(rc.t),
            rc.width,
            rc.height,
        )
        .unwrap_or_else(|e| panic!("camera {}: {e}", rc.name));
        assert_eq!(rc.points.len(), rc.pixels.len(), "camera {}", rc.name);
        let points: Vec<Vec3> = rc.points.iter().map(|&p| Vec3::from(p)).collect();
        let mut projected = Vec::new();
        cam.project_all(&points, &mut projected);
        for (i, (got, want)) in projected.iter().zip(&rc.pixels).enumerate() {
            let got = got.unwrap_or_else(|| panic!("camera {} point {i} did not project", rc.name));
            assert_eq!(
                Some(got),
                cam.project(&points[i]),
                "project_all disagrees with project"
            );
            let err = (got.x - want[0]).abs().max((got.y - want[1]).abs());
            if err > worst.0 || worst.1.is_empty() {
                worst = (
                    err,
                    format!("camera {} point {i}: ours {got}, OpenCV {want:?}", rc.name),
                );
            }
            checked += 1;
        }
    }
    println!(
        "checked {checked} points against OpenCV {}; worst error {:.3e} px ({})",
        reference.opencv_version, worst.0, worst.1
    );
    assert!(
        worst.0 < TOLERANCE_PX,
        "worst error {:.3e} px at {}",
        worst.0,
        worst.1
    );
}
