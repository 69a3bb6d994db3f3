//! `clothfit fit` end to end on a tiny synthetic scene: a complete result directory.

use clothfit_tests::{clothfit, read_result};

#[test]
fn fit_writes_a_complete_result_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    let scene = scene.to_str().unwrap();
    clothfit(&[
        "synth",
        "--out",
        scene,
        "--resolution",
        "6",
        "--frames",
        "8",
        "--size",
        "160,120",
    ])
    .success();
    let out = tmp.path().join("fit");
    let run = clothfit(&[
        "fit",
        scene,
        "--out",
        out.to_str().unwrap(),
        "--max-evaluations",
        "6",
        "--threads",
        "2",
    ])
    .success();
    let result = read_result(&out);
    assert_eq!(result["frames"].as_array().unwrap().len(), 8);
    let stretch = result["fabric"]["stretch"].as_f64().unwrap();
    assert!(
        (50.0..=5000.0).contains(&stretch),
        "stretch {stretch} outside its bounds"
    );
    assert!(result["evaluations"].as_u64().unwrap() >= 1);
    assert_eq!(result["workers"].as_u64(), Some(2));
    for path in [
        "mesh/000007.obj",
        "overlay/cam0/000007.png",
        "overlay/cam2/000007.png",
        "plots/error_per_frame.png",
        "plots/progress_evaluations.png",
        "plots/progress_time.png",
    ] {
        assert!(out.join(path).exists(), "{path} missing");
    }
    assert!(
        run.stdout().contains("against the truth"),
        "{}",
        run.stdout()
    );
    // Frame 0 is the known flat pose: every camera sees it exactly.
    for cam in ["cam0", "cam1", "cam2"] {
        assert_eq!(
            result["frames"][0]["cameras"][cam]["iou"].as_f64(),
            Some(1.0),
            "{cam}"
        );
    }
}
