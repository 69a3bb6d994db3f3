//! `clothfit synth` writes textured colour frames beside the masks, and `--no-images` skips them.

use std::path::Path;

use clothfit_cloth::io::{image_path, mask_path, masks_file, read_mask_png};
use clothfit_tests::{clothfit, small_scene, synth_masks_only};

const CAMERAS: [&str; 3] = ["cam0", "cam1", "cam2"];

/// The plain background: grey, 118 ± 3 (the renderer's default).
fn is_background(p: &image::Rgb<u8>) -> bool {
    let [r, g, b] = p.0;
    r == g && g == b && (115..=121).contains(&r)
}

#[test]
fn synth_writes_a_colour_frame_per_camera_and_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), 2);
    let dir = Path::new(&scene);
    for camera in CAMERAS {
        for frame in 0..2 {
            let path = image_path(dir, camera, frame);
            let image = image::open(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
                .into_rgb8();
            assert_eq!(image.dimensions(), (320, 240), "{}", path.display());
            let mask = read_mask_png(&mask_path(dir, camera, frame)).unwrap();
            let (mut cloth, mut printed) = (0u64, 0u64);
            for (x, y, p) in image.enumerate_pixels() {
                if mask.get(x, y) {
                    cloth += 1;
                    printed += u64::from(!is_background(p));
                } else {
                    assert!(is_background(p), "{camera} {frame}: ({x}, {y}) is {p:?}");
                }
            }
            // Shaded print may hit the background's grey by chance, but hardly ever.
            assert!(cloth > 0, "{camera} {frame}: no cloth");
            assert!(
                printed * 100 >= cloth * 99,
                "{camera} {frame}: {printed} of {cloth} cloth pixels look like background"
            );
        }
    }
    assert!(
        !image_path(dir, "cam0", 2).exists(),
        "a frame past the clip"
    );
}

#[test]
fn no_images_writes_none() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("scene");
    synth_masks_only(&out, 6, 2, &[]).success();
    assert!(
        mask_path(&out, "cam0", 0).exists(),
        "masks are still written"
    );
    assert!(
        !out.join("images").exists(),
        "images/ written despite --no-images"
    );
}

#[test]
fn substeps_set_the_truth_and_the_written_scene_alike() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("scene");
    let p = out.to_str().unwrap();
    synth_masks_only(&out, 6, 30, &["--substeps", "8"]).success();
    let toml = std::fs::read_to_string(out.join("scene.toml")).unwrap();
    assert!(toml.contains("substeps = 8"), "{toml}");
    // The scene as written repeats the truth's masks exactly, so both used 8 substeps.
    let result = tmp.path().join("replay");
    clothfit_tests::simulate_truth(p, &result).success();
    let result = clothfit_tests::read_result(&result);
    for frame in result["frames"].as_array().unwrap() {
        for (camera, score) in frame["cameras"].as_object().unwrap() {
            assert_eq!(score["iou"].as_f64(), Some(1.0), "{camera}: {frame}");
        }
    }
    clothfit(&["synth", "--out", p, "--substeps", "0"]).failure_mentioning("substeps");
}

#[test]
fn synth_writes_the_fit_cameras_prints_and_a_print_table_and_masks_rewrites_them() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), 3);
    let dir = Path::new(&scene);
    let toml = std::fs::read_to_string(dir.join("scene.toml")).unwrap();
    assert!(
        toml.contains("[print]\nmasks = \"prints\"\nweight = 0.2"),
        "{toml}"
    );
    let print_path = |camera: &str, frame| dir.join(masks_file(Path::new("prints"), camera, frame));
    for camera in ["cam0", "cam1"] {
        let print = read_mask_png(&print_path(camera, 2)).unwrap();
        let mask = read_mask_png(&mask_path(dir, camera, 2)).unwrap();
        let (mut on_cloth, mut printed) = (0u64, 0u64);
        for y in 0..print.height() {
            for x in 0..print.width() {
                printed += u64::from(print.get(x, y));
                on_cloth += u64::from(print.get(x, y) && mask.get(x, y));
            }
        }
        assert_eq!(on_cloth, printed, "{camera}: print off the cloth");
        let share = printed as f64 / mask.count_ones() as f64;
        assert!(
            (0.05..0.5).contains(&share),
            "{camera}: {share} of the cloth is print"
        );
    }
    assert!(
        !dir.join("prints/cam2").exists(),
        "the validation camera has none"
    );

    // `clothfit masks --prints` extracts the same from the colour frames, and a command that
    // loads the scene does when they are missing.
    let written = read_mask_png(&print_path("cam1", 2)).unwrap();
    std::fs::remove_dir_all(dir.join("prints")).unwrap();
    clothfit(&["masks", &scene, "--prints", "prints"]).success();
    assert_eq!(read_mask_png(&print_path("cam1", 2)).unwrap(), written);
    std::fs::remove_dir_all(dir.join("prints")).unwrap();
    let out = tmp.path().join("sim");
    clothfit_tests::simulate_truth(&scene, &out).success();
    assert_eq!(read_mask_png(&print_path("cam1", 2)).unwrap(), written);

    let plain = tmp.path().join("plain");
    clothfit(&[
        "synth",
        "--out",
        plain.to_str().unwrap(),
        "--resolution",
        "10",
        "--frames",
        "2",
        "--size",
        "320,240",
        "--print-weight",
        "0",
    ])
    .success();
    assert!(!plain.join("prints").exists());
    let toml = std::fs::read_to_string(plain.join("scene.toml")).unwrap();
    assert!(!toml.contains("[print]"), "{toml}");
}
