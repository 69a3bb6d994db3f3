//! `clothfit bench attractors` on a small scene: it tracks what is missing, fits once without
//! and once per (method, law, stiffness) with attractors, and writes the table and plots.

use clothfit_tests::{clothfit, small_scene};

#[test]
fn the_attractor_sweep_writes_its_table_and_plots() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = small_scene(tmp.path(), 6);
    let out = tmp.path().join("bench");
    let run = clothfit(&[
        "bench",
        "attractors",
        &scene,
        "--methods",
        "uvless,markers",
        "--laws",
        "linear,inverse-square",
        "--stiffness",
        "0.1,10",
        "--frames",
        "5",
        "--out",
        out.to_str().unwrap(),
    ])
    .success();
    assert!(
        run.stdout().contains("0 of 8 attracted fits diverged"),
        "{}",
        run.stdout()
    );
    let csv = std::fs::read_to_string(out.join("attractors.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(
        rows.len(),
        1 + 2 * 2 * 2,
        "the baseline and one row per fit:\n{csv}"
    );
    assert_eq!(rows[0][..3], ["none", "", "0"]);
    assert_eq!(rows[0][4], "1.00000", "the baseline is its own reference");
    for row in &rows {
        let residual: f64 = row[3].parse().unwrap();
        assert!(residual.is_finite() && residual > 0.0, "{row:?}");
    }
    // The sweep tracked the scene once and kept the tracks for the next run.
    assert!(std::path::Path::new(&scene)
        .join("tracks/uvless.json")
        .is_file());
    for plot in ["attractors_residual.png", "attractors_vertex.png"] {
        assert!(out.join("plots").join(plot).is_file(), "{plot}");
    }
}
