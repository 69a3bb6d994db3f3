//! Fits that use tracks: perfect 3-D markers derived from the synthetic truth must pull the
//! fitted cloth closer to the true one than the silhouettes alone do, and with
//! `--untracked-search` the fabric must be the one the silhouettes alone rank best.

use std::path::Path;

use clothfit_cloth::io::read_obj;
use clothfit_cloth::tracks::write_tracks;
use clothfit_tests::{clothfit, truth_tracks};

const FRAMES: u32 = 12;
const MARKERS: usize = 20;
/// N/m per marker: a light pull next to the cloth's own springs.
const STIFFNESS: f64 = 10.0;

/// The `[tracking]` table naming the truth tracks.
fn tracking_table() -> String {
    format!("\n[tracking]\ntracks = \"tracks/reference.json\"\nlaw = \"linear\"\nstiffness = {STIFFNESS}\n")
}

/// Fits `scene` (its first `FRAMES` frames, a short outer search) into `out`.
fn fit(scene: &Path, out: &Path, extra: &[&str]) {
    let frames = FRAMES.to_string();
    let mut args = vec![
        "fit",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--frames",
        &frames,
        "--max-evaluations",
        "4",
        "--threads",
        "2",
    ];
    args.extend_from_slice(extra);
    clothfit(&args).success();
}

/// The fabric a fit wrote to its `result.json`.
fn fitted_fabric(out: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("result.json")).unwrap();
    let result: serde_json::Value = serde_json::from_str(&text).unwrap();
    result["fabric"].clone()
}

/// Mean distance of the fitted vertices from the true ones over the fitted frames, m.
fn vertex_error(scene: &Path, out: &Path) -> f64 {
    let per_frame: Vec<f64> = (0..FRAMES)
        .map(|frame| {
            let name = format!("{frame:06}.obj");
            let (found, _) = read_obj(&out.join("mesh").join(&name)).unwrap();
            let (truth, _) = read_obj(&scene.join("truth/mesh").join(&name)).unwrap();
            assert_eq!(found.len(), truth.len(), "frame {frame}");
            let sum: f64 = found.iter().zip(&truth).map(|(p, q)| (p - q).norm()).sum();
            sum / found.len() as f64
        })
        .collect();
    per_frame.iter().sum::<f64>() / per_frame.len() as f64
}

#[test]
fn truth_markers_lower_the_vertex_error_of_a_fit() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("scene");
    clothfit(&[
        "synth",
        "--out",
        scene.to_str().unwrap(),
        "--resolution",
        "10",
        "--frames",
        &FRAMES.to_string(),
        "--size",
        "160,120",
        "--no-images",
    ])
    .success();
    let tracks = truth_tracks(&scene, FRAMES, MARKERS).unwrap();
    assert_eq!(tracks.frame(1).len(), MARKERS);
    write_tracks(&scene.join("tracks/reference.json"), &tracks).unwrap();

    let plain = tmp.path().join("plain");
    fit(&scene, &plain, &[]);
    let toml = scene.join("scene.toml");
    let mut text = std::fs::read_to_string(&toml).unwrap();
    text += &tracking_table();
    std::fs::write(&toml, text).unwrap();
    let tracked = tmp.path().join("tracked");
    fit(&scene, &tracked, &[]);
    let searched_plain = tmp.path().join("searched-plain");
    fit(&scene, &searched_plain, &["--untracked-search"]);

    let (without, with) = (vertex_error(&scene, &plain), vertex_error(&scene, &tracked));
    println!(
        "mean vertex error: {:.2} mm without tracks, {:.2} mm with",
        1e3 * without,
        1e3 * with
    );
    assert!(
        with < without,
        "tracks did not help: {:.2} mm with, {:.2} mm without",
        1e3 * with,
        1e3 * without
    );
    // The search without tracks is the untracked scene's search, to the bit; the result is
    // still pulled.
    assert_eq!(fitted_fabric(&searched_plain), fitted_fabric(&plain));
    let searched = vertex_error(&scene, &searched_plain);
    println!(
        "with tracks in the result fits only: {:.2} mm",
        1e3 * searched
    );
    assert!(
        searched < without,
        "tracks in the result fits did not help: {:.2} mm with, {:.2} mm without",
        1e3 * searched,
        1e3 * without
    );
}
