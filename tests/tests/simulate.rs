//! `clothfit synth` then `clothfit simulate`: the truth reproduces the observed masks exactly,
//! anything else does not, and bad requests get clear errors.

use clothfit_tests::{clothfit, read_result, simulate_truth, small_scene, synth_masks_only};

fn ious(result: &serde_json::Value) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    for frame in result["frames"].as_array().expect("frames") {
        for (name, cam) in frame["cameras"].as_object().expect("cameras") {
            out.push((name.clone(), cam["iou"].as_f64().expect("iou")));
        }
    }
    out
}

#[test]
fn simulating_the_truth_reproduces_every_mask_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), 30);
    let out = tmp.path().join("sim");
    let run = simulate_truth(&scene, &out).success();
    let result = read_result(&out);
    assert_eq!(result["frames"].as_array().unwrap().len(), 30);
    let ious = ious(&result);
    assert_eq!(ious.len(), 30 * 3, "3 cameras per frame");
    for (name, iou) in &ious {
        assert_eq!(*iou, 1.0, "{name}: IoU {iou}");
    }
    assert_eq!(result["total_error"].as_f64(), Some(0.0));
    assert!(run.stdout().contains("cam2 (validate)"), "{}", run.stdout());
    // The outputs a user looks at are there.
    assert!(out.join("mesh/000029.obj").exists());
    assert!(out.join("masks/cam2/000029.png").exists());
    assert!(out.join("overlay/cam0/000029.png").exists());
    // The validation camera is marked as such.
    assert_eq!(result["frames"][0]["cameras"]["cam2"]["use"], "validate");
}

#[test]
fn a_scene_whose_silhouettes_pull_still_reproduces_its_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    synth_masks_only(&scene, 10, 40, &["--silhouette-pull", "1600"]).success();
    let text = std::fs::read_to_string(scene.join("scene.toml")).unwrap();
    assert!(text.contains("[silhouette_pull]\nrate = 1600.0"), "{text}");
    let out = tmp.path().join("sim");
    simulate_truth(scene.to_str().unwrap(), &out).success();
    let result = read_result(&out);
    for (name, iou) in ious(&result) {
        assert_eq!(iou, 1.0, "{name}: IoU {iou}");
    }
}

#[test]
fn a_different_fabric_does_not_reproduce_the_masks() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), 30);
    let out = tmp.path().join("sim");
    clothfit(&[
        "simulate",
        &scene,
        "--out",
        out.to_str().unwrap(),
        "--fabric",
        "stretch=60,bend=0.5",
        "--driven",
        "truth",
    ])
    .success();
    let worst = ious(&read_result(&out))
        .into_iter()
        .map(|(_, i)| i)
        .fold(1.0, f64::min);
    assert!(
        worst < 0.99,
        "a very different fabric still matched: worst IoU {worst}"
    );
}

#[test]
fn simulate_explains_what_is_missing_or_wrong() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), 5);
    let out = tmp.path().join("sim");
    let out = out.to_str().unwrap();
    // The synthetic scene's corner motion is to be fitted, so simulate needs it given.
    clothfit(&["simulate", &scene, "--out", out]).failure_mentioning("--driven truth");
    clothfit(&[
        "simulate", &scene, "--out", out, "--driven", "truth", "--fabric", "strech=1",
    ])
    .failure_mentioning("unknown parameter `strech`");
    clothfit(&["simulate", &scene, "--out", out, "--driven", "nowhere.csv"])
        .failure_mentioning("nowhere.csv");
    let missing = tmp.path().join("no-such-scene");
    clothfit(&["simulate", missing.to_str().unwrap(), "--out", out])
        .failure_mentioning("scene.toml");
}

#[test]
fn synth_is_reproducible_and_seeded() {
    let tmp = tempfile::tempdir().unwrap();
    let synth = |name: &str, seed: &str| {
        let dir = tmp.path().join(name);
        clothfit(&[
            "synth",
            "--out",
            dir.to_str().unwrap(),
            "--resolution",
            "6",
            "--frames",
            "12",
            "--seed",
            seed,
            "--size",
            "160,120",
        ])
        .success();
        std::fs::read_to_string(dir.join("truth/driven.csv")).unwrap()
    };
    assert_eq!(synth("a", "7"), synth("b", "7"));
    assert_ne!(synth("a", "7"), synth("c", "8"));
}
