//! Calibration files: what OpenCV writes is read back exactly, an `rvec`/`tvec` file gives the
//! camera `cv::projectPoints` would use, and broken files are refused naming file and field.

use std::path::Path;

use clothfit_cloth::camera::Camera;
use clothfit_cloth::math::{Mat3, Vec3};
use clothfit_tracking::{read_calibration, write_calibration, Calibration, TrackingError};
use opencv::core::{Mat, Point2d, Point3d, Vector};

/// A file as `cv::FileStorage` writes one after `cv::calibrateCamera` (rvec/tvec form).
const RVEC_FILE: &str = "%YAML:1.0
---
image_width: 640
image_height: 480
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 512.5, 0., 321.25, 0., 508.0, 239.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.21, 0.043, 0.0012, -0.0007, 0.011 ]
rvec: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 2.1, 0.3, -0.2 ]
tvec: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -0.4, 0.2, 3.1 ]
";

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn an_rvec_tvec_file_projects_as_opencv_does() {
    let dir = tempfile::tempdir().unwrap();
    let c = read_calibration(&write(dir.path(), "cam.yml", RVEC_FILE)).unwrap();
    assert_eq!(c.image_size, Some([640, 480]));
    assert_eq!(c.dist, [-0.21, 0.043, 0.0012, -0.0007, 0.011]);
    let [w, h] = c.image_size.unwrap();
    let camera = Camera::new(c.k, c.dist, c.r, c.t, w, h).expect("a rotation and a valid K");

    let points = [
        Vec3::new(0.1, 0.0, 0.2),
        Vec3::new(0.7, 0.3, 0.9),
        Vec3::new(-0.2, 0.1, 0.5),
    ];
    let object: Vector<Point3d> = points.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
    let mut image: Vector<Point2d> = Vector::new();
    opencv::calib3d::project_points(
        &object,
        &Mat::from_slice(&[2.1, 0.3, -0.2]).unwrap(),
        &Mat::from_slice(&[-0.4, 0.2, 3.1]).unwrap(),
        &Mat::from_slice_2d(&[[512.5, 0., 321.25], [0., 508.0, 239.5], [0., 0., 1.]]).unwrap(),
        &Mat::from_slice(&c.dist).unwrap(),
        &mut image,
        &mut opencv::core::no_array(),
        0.0,
    )
    .unwrap();
    for (p, expected) in points.iter().zip(image.iter()) {
        let q = camera.project(p).expect("in front of the camera");
        assert!(
            (q.x - expected.x).abs() < 1e-9 && (q.y - expected.y).abs() < 1e-9,
            "{q} vs ({}, {})",
            expected.x,
            expected.y
        );
    }
}

#[test]
fn a_written_calibration_reads_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let k = Mat3::new(500.0, 0.0, 320.0, 0.0, 480.0, 240.0, 0.0, 0.0, 1.0);
    let cam = Camera::look_at(
        k,
        [0.01, -0.02, 0.0, 0.0, 0.003],
        &Vec3::new(1.5, 2.0, 2.5),
        &Vec3::new(0.5, 0.0, 0.5),
        &Vec3::y(),
        640,
        480,
    )
    .unwrap();
    let calibration = Calibration {
        k: *cam.k(),
        dist: *cam.dist(),
        r: *cam.r(),
        t: *cam.t(),
        image_size: Some([640, 480]),
    };
    for name in ["cam.yml", "cam.xml", "cam.json"] {
        let path = dir.path().join(name);
        write_calibration(&path, &calibration).unwrap();
        assert_eq!(read_calibration(&path).unwrap(), calibration, "{name}");
    }
}

#[test]
fn broken_files_name_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "no-k.yml",
            RVEC_FILE.replace("camera_matrix", "camera_matrx"),
            "camera_matrix",
        ),
        ("no-pose.yml", RVEC_FILE.replace("rvec", "rvex"), "R"),
        (
            "short-t.yml",
            RVEC_FILE
                .replace("data: [ -0.4, 0.2, 3.1 ]", "data: [ -0.4, 0.2 ]")
                .replace(
                    "rows: 3\n   cols: 1\n   dt: d\n   data: [ -0.4",
                    "rows: 2\n   cols: 1\n   dt: d\n   data: [ -0.4",
                ),
            "tvec",
        ),
        (
            "nan.yml",
            RVEC_FILE.replace("512.5", ".nan"),
            "camera_matrix",
        ),
        (
            "garbage.yml",
            "this is not a calibration\n: : :".to_string(),
            "path",
        ),
    ];
    for (name, text, field) in cases {
        let path = write(dir.path(), name, &text);
        let err = read_calibration(&path).expect_err(name);
        let msg = err.to_string();
        assert!(msg.contains(name) && msg.contains(field), "{name}: {msg}");
        assert!(
            matches!(
                err,
                TrackingError::Calibration { .. } | TrackingError::OpenCv { .. }
            ),
            "{name}: {err:?}"
        );
    }
    let missing = read_calibration(&dir.path().join("absent.yml")).unwrap_err();
    assert!(
        missing
            .to_string()
            .contains("absent.yml: path: no such file"),
        "{missing}"
    );
}
