//! `clothfit track` and `clothfit masks` from the command line: footage in, tracks, report and
//! plots out; silhouettes extracted when a scene has only colour frames; bad input refused.

use std::path::Path;

use clothfit_cloth::io::{mask_path, read_mask_png};
use clothfit_cloth::tracks::read_tracks;
use clothfit_tests::{clothfit, small_scene};

#[test]
fn track_writes_tracks_report_and_plots_for_every_method() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), 12);
    let out = tmp.path().join("tracks");
    let run = clothfit(&["track", &scene, "--out", out.to_str().unwrap()]).success();
    let methods = [
        "markers",
        "reference",
        "frame-to-frame",
        "multi-reference",
        "lk",
        "uvless",
        "lk-uvless",
    ];
    for method in methods {
        let tracks = read_tracks(&out.join(format!("{method}.json"))).unwrap();
        assert_eq!(tracks.method, method);
        assert_eq!(tracks.frames.len(), 12);
        assert!(!tracks.is_empty(), "{method}: tracked nothing");
        assert!(run.stdout().contains(method), "summary lacks {method}");
    }
    let report = std::fs::read_to_string(out.join("report.csv")).unwrap();
    assert_eq!(
        report.lines().count(),
        1 + 7 * 12,
        "a row per method and frame"
    );
    for plot in [
        "tracked.png",
        "tracked_error_px.png",
        "tracked_error_mm.png",
    ] {
        let image = image::open(out.join("plots").join(plot)).unwrap();
        assert!(image.width() > 100, "{plot}");
    }
}

#[test]
fn a_scene_with_only_colour_frames_gets_its_masks_extracted() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), 3);
    let dir = Path::new(&scene);
    let truth = read_mask_png(&mask_path(dir, "cam1", 2)).unwrap();
    std::fs::remove_dir_all(dir.join("masks")).unwrap();
    clothfit(&["masks", &scene]).success();
    let extracted = read_mask_png(&mask_path(dir, "cam1", 2)).unwrap();
    let (mut both, mut either) = (0u32, 0u32);
    for y in 0..truth.height() {
        for x in 0..truth.width() {
            both += u32::from(truth.get(x, y) && extracted.get(x, y));
            either += u32::from(truth.get(x, y) || extracted.get(x, y));
        }
    }
    let iou = f64::from(both) / f64::from(either);
    assert!(iou >= 0.98, "IoU {iou}");

    // Commands that need masks extract them on their own.
    std::fs::remove_dir_all(dir.join("masks")).unwrap();
    clothfit(&["track", &scene, "--method", "uvless"]).success();
    assert!(mask_path(dir, "cam0", 0).is_file());
}

#[test]
fn bad_track_input_is_refused_with_a_reason() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), 3);
    clothfit(&["track", &scene, "--method", "sift-magic"])
        .failure_mentioning("unknown tracking method `sift-magic`");
    std::fs::remove_file(Path::new(&scene).join("images/cam0/000001.png")).unwrap();
    clothfit(&["track", &scene, "--method", "lk"]).failure_mentioning("000001.png: no such file");
    clothfit(&["track", &tmp.path().join("absent").to_string_lossy()])
        .failure_mentioning("scene.toml");
}

#[test]
fn a_fit_tracks_a_scene_whose_tracks_file_is_missing() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), 4);
    let dir = Path::new(&scene);
    let toml = dir.join("scene.toml");
    let mut text = std::fs::read_to_string(&toml).unwrap();
    text.push_str("\n[tracking]\ntracks = \"tracks/uvless.json\"\nstiffness = 1.0\n");
    std::fs::write(&toml, text).unwrap();
    let out = tmp.path().join("fit");
    clothfit(&[
        "fit",
        &scene,
        "--out",
        out.to_str().unwrap(),
        "--frames",
        "3",
        "--max-evaluations",
        "1",
    ])
    .success();
    let tracks = read_tracks(&dir.join("tracks/uvless.json")).unwrap();
    assert_eq!(tracks.method, "uvless");
    assert!(!tracks.is_empty());
    assert!(out.join("result.json").is_file());
}

#[test]
fn a_scene_recorded_as_video_is_masked_and_tracked() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    let s = scene.to_str().unwrap();
    clothfit(&[
        "synth",
        "--out",
        s,
        "--resolution",
        "10",
        "--frames",
        "6",
        "--size",
        "320,240",
        "--no-images",
        "--video",
    ])
    .success();
    assert!(scene.join("cam0.avi").is_file() && !scene.join("images").exists());
    let truth = read_mask_png(&mask_path(&scene, "cam0", 5)).unwrap();
    std::fs::remove_dir_all(scene.join("masks")).unwrap();
    let out = tmp.path().join("tracks");
    clothfit(&[
        "track",
        s,
        "--method",
        "uvless",
        "--out",
        out.to_str().unwrap(),
    ])
    .success();
    let extracted = read_mask_png(&mask_path(&scene, "cam0", 5)).unwrap();
    let (mut both, mut either) = (0u32, 0u32);
    for y in 0..truth.height() {
        for x in 0..truth.width() {
            both += u32::from(truth.get(x, y) && extracted.get(x, y));
            either += u32::from(truth.get(x, y) || extracted.get(x, y));
        }
    }
    assert!(
        f64::from(both) / f64::from(either) >= 0.98,
        "{both}/{either}"
    );
    assert!(!read_tracks(&out.join("uvless.json")).unwrap().is_empty());

    // A video shorter than the scene is named.
    std::fs::remove_dir_all(scene.join("masks")).unwrap();
    let toml = scene.join("scene.toml");
    let text = std::fs::read_to_string(&toml)
        .unwrap()
        .replace("frames = 6", "frames = 9");
    std::fs::write(&toml, text).unwrap();
    clothfit(&["masks", s]).failure_mentioning("cam0.avi: has 6 frames; the scene needs 9");
}
