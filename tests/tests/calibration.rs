//! A camera given by an OpenCV calibration file (`calib = "calib/<camera>.yml"`) is the same
//! camera as its inline values: simulating the truth through it reproduces its masks exactly.

use std::path::Path;

use clothfit_cloth::io::SCENE_FILE;
use clothfit_cloth::scene::Scene;
use clothfit_tests::{clothfit, read_result, simulate_truth, small_scene};
use clothfit_tracking::{write_calibration, Calibration};

/// Moves camera `index`'s values from scene.toml into `calib/<name>.yml`.
fn move_camera_to_calib_file(dir: &Path, index: usize) {
    let path = dir.join(SCENE_FILE);
    let text = std::fs::read_to_string(&path).unwrap();
    let scene = Scene::from_toml_str(&text, &path).unwrap();
    let camera = &scene.cameras[index];
    let calibration = Calibration {
        k: *camera.camera.k(),
        dist: *camera.camera.dist(),
        r: *camera.camera.r(),
        t: *camera.camera.t(),
        image_size: Some([camera.camera.width(), camera.camera.height()]),
    };
    let rel = format!("calib/{}.yml", camera.name);
    std::fs::create_dir_all(dir.join("calib")).unwrap();
    write_calibration(&dir.join(&rel), &calibration).unwrap();
    let mut table: toml::Table = text.parse().unwrap();
    let cameras = table["camera"].as_array_mut().unwrap();
    let entry = cameras[index].as_table_mut().unwrap();
    for key in ["K", "dist", "R", "t", "image_size"] {
        entry.remove(key);
    }
    entry.insert("calib".into(), rel.into());
    std::fs::write(&path, toml::to_string(&table).unwrap()).unwrap();
}

#[test]
fn a_calibration_file_gives_the_inline_camera() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), 4);
    move_camera_to_calib_file(Path::new(&scene), 1);
    let out = tmp.path().join("sim");
    simulate_truth(&scene, &out).success();
    let result = read_result(&out);
    for frame in result["frames"].as_array().unwrap() {
        for (name, score) in frame["cameras"].as_object().unwrap() {
            assert_eq!(score["iou"].as_f64(), Some(1.0), "{name}: {score}");
        }
    }
    // The job a coordinator gets is self-contained: the values travel inline.
    let fit_out = tmp.path().join("fit");
    clothfit(&[
        "fit",
        &scene,
        "--out",
        fit_out.to_str().unwrap(),
        "--frames",
        "2",
        "--max-evaluations",
        "1",
    ])
    .success();
}

#[test]
fn calibration_mistakes_name_the_file_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), 2);
    let dir = Path::new(&scene);
    move_camera_to_calib_file(dir, 0);
    let path = dir.join(SCENE_FILE);
    let text = std::fs::read_to_string(&path).unwrap();

    std::fs::write(dir.join("calib/cam0.yml"), "%YAML:1.0\n---\nrvec: [1, 2]\n").unwrap();
    simulate_truth(&scene, &tmp.path().join("x"))
        .failure_mentioning("cam0.yml: camera_matrix: missing");

    let both = text.replacen(
        "calib = ",
        "K = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\ncalib = ",
        1,
    );
    std::fs::write(&path, both).unwrap();
    simulate_truth(&scene, &tmp.path().join("x"))
        .failure_mentioning("camera[0].K: given inline and by calib");
}
