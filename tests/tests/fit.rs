//! `clothfit fit` end to end on a tiny synthetic scene: a complete result directory.

use clothfit_tests::{clothfit, read_result, synth_masks_only};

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
    replaying_the_result_gives_it_back(scene, &out);
}

/// `clothfit simulate --result` runs the fit's fabric, pose and motion as the fit simulated
/// them: the same scores and meshes to the bit. A result that does not fit the scene is an
/// error naming the file.
fn replaying_the_result_gives_it_back(scene: &str, fit: &std::path::Path) {
    let replay = fit.with_file_name("replay");
    let simulate = |result: &std::path::Path| {
        clothfit(&[
            "simulate",
            scene,
            "--out",
            replay.to_str().unwrap(),
            "--result",
            result.to_str().unwrap(),
        ])
    };
    simulate(&fit.join("result.json")).success();
    let (fitted, replayed) = (read_result(fit), read_result(&replay));
    for key in ["fabric", "initial_pose", "frames", "total_error"] {
        assert_eq!(fitted[key], replayed[key], "{key}");
    }
    for frame in 0..8 {
        let mesh = format!("mesh/{frame:06}.obj");
        let read = |dir: &std::path::Path| std::fs::read(dir.join(&mesh)).unwrap();
        assert!(read(fit) == read(&replay), "{mesh} differs");
    }
    // Three frames of the scene's eight.
    let mut short = fitted.clone();
    short["frames"].as_array_mut().unwrap().truncate(3);
    let short_json = fit.with_file_name("short.json");
    std::fs::write(&short_json, short.to_string()).unwrap();
    simulate(&short_json).failure_mentioning("short.json: has 3 frames, the scene needs 8");
}

/// A 6×6 scene with its fabric fixed: every `[fit.bounds.*]` table dropped.
fn fixed_fabric_scene(scene: &std::path::Path) {
    synth_masks_only(scene, 6, 6, &[]).success();
    let toml = std::fs::read_to_string(scene.join("scene.toml")).unwrap();
    let mut fixed = String::new();
    let mut skipping = false;
    for line in toml.lines() {
        if line.starts_with('[') {
            skipping = line.starts_with("[fit.bounds");
        }
        if !skipping {
            fixed.push_str(line);
            fixed.push('\n');
        }
    }
    assert_ne!(
        fixed, toml,
        "the synthetic scene has free parameters to drop"
    );
    std::fs::write(scene.join("scene.toml"), fixed).unwrap();
}

#[test]
fn a_scene_with_no_free_parameters_is_fitted_at_its_fabric() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    fixed_fabric_scene(&scene);
    let out = tmp.path().join("fit");
    let dir = scene.to_str().unwrap();
    clothfit(&["fit", dir, "--out", out.to_str().unwrap(), "--threads", "2"]).success();
    let result = read_result(&out);
    assert_eq!(result["frames"].as_array().unwrap().len(), 6);
    // Its progress plots are drawn from an empty history.
    for plot in ["progress_evaluations.png", "progress_time.png"] {
        let path = out.join("plots").join(plot);
        assert!(
            std::fs::metadata(&path).is_ok_and(|m| m.len() > 0),
            "{}",
            path.display()
        );
    }
}

/// The one-frame simulations `clothfit fit` ran on a fixed-fabric scene, with `baseline` and
/// then with `variant` arguments.
fn simulations(baseline: &[&str], variant: &[&str]) -> (u64, u64) {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    fixed_fabric_scene(&scene);
    let dir = scene.to_str().unwrap();
    let run = |name: &str, extra: &[&str]| {
        let out = tmp.path().join(name);
        let out = out.to_str().unwrap();
        let args = [
            "fit",
            dir,
            "--out",
            out,
            "--threads",
            "2",
            "--lookaheads",
            "0.5",
        ];
        let stdout = clothfit(&[&args[..], extra].concat()).success().stdout();
        // "… (0 stopped early), N one-frame simulations, …"
        let count = stdout
            .split(" one-frame simulations")
            .next()
            .and_then(|head| head.rsplit(' ').next())
            .and_then(|n| n.parse::<u64>().ok());
        count.unwrap_or_else(|| panic!("no simulation count in {stdout}"))
    };
    (run("baseline", baseline), run("variant", variant))
}

/// `--frame-tolerance-mm` reaches the frame searches: a coarser tolerance stops each one
/// sooner.
#[test]
fn a_coarser_frame_tolerance_runs_fewer_simulations() {
    let (fine, coarse) = simulations(&[], &["--frame-tolerance-mm", "8"]);
    assert!(coarse < fine, "8 mm: {coarse} simulations, 2 mm: {fine}");
}

/// `--search-frame-tolerance-mm` reaches the search's frame searches (here the pose trials,
/// the scene having no free fabric parameter): a coarser one stops them sooner.
#[test]
fn a_coarser_search_frame_tolerance_runs_fewer_simulations() {
    // Without the memo, through which the pose trials at the fit's own tolerance share steps
    // with the fit over every frame.
    let pose = ["--estimate-pose", "--no-memo"];
    let (fine, coarse) = simulations(
        &pose,
        &[&pose[..], &["--search-frame-tolerance-mm", "8"]].concat(),
    );
    assert!(coarse < fine, "8 mm: {coarse} simulations, 2 mm: {fine}");
}

/// `--no-cache` reaches the frame searches: points they revisit are simulated again.
#[test]
fn without_the_cache_revisited_points_are_simulated_again() {
    let (cached, uncached) = simulations(&[], &["--no-cache"]);
    assert!(
        uncached > cached,
        "without the cache {uncached} simulations, with it {cached}"
    );
}

/// Ctrl-C (SIGINT) stops a fit cleanly with the best result found so far, written in full.
#[test]
fn an_interrupted_fit_writes_the_best_result_found_so_far() {
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};

    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    synth_masks_only(&scene, 8, 60, &[]).success();
    let (out, log) = (tmp.path().join("fit"), tmp.path().join("fit.log"));
    let mut child = Command::new(clothfit_tests::clothfit_bin())
        .args([
            "fit",
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--threads", "2"])
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let text = || std::fs::read_to_string(&log).unwrap_or_default();
    // Interrupt it a few seconds into the outer search, once candidates have finished.
    let started = Instant::now();
    while !text().contains("outer search") {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no search:\n{}",
            text()
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "ended early:\n{}",
            text()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_secs(5));
    let pid = nix::unistd::Pid::from_raw(i32::try_from(child.id()).unwrap());
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}:\n{}", text());
    assert!(text().contains("cancelled"), "{}", text());
    // Cut short in the first stage, the best so far is a candidate's fit of its 40 frames.
    let result = read_result(&out);
    assert_eq!(result["frames"].as_array().unwrap().len(), 40);
    assert!(out.join("mesh/000039.obj").exists());
    assert!(out.join("plots/progress_time.png").exists());
}
