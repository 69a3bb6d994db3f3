//! `clothfit bench sensitivity` on a small scene: unperturbed runs repeat the reference exactly,
//! perturbed ones stray from it, a looser solver tolerance takes fewer iterations, and every
//! run is in the CSV.

use clothfit_tests::clothfit;

#[test]
fn the_sensitivity_table_measures_each_substep_noise_and_seed() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("sensitivity.csv");
    let run = clothfit(&[
        "bench",
        "sensitivity",
        "--resolution",
        "6",
        "--frames",
        "40",
        "--substeps",
        "2,4",
        "--noise-mm",
        "0,5",
        "--seeds",
        "2",
        "--cg-tolerances",
        "1e-5,1e-2",
        "--csv",
        csv.to_str().unwrap(),
    ])
    .success();
    assert!(run.stdout().contains("median mm"), "{}", run.stdout());
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 2 * 2 * 2 * 2, "{text}");
    for row in &rows {
        let (tolerance, exact_mm, cg_per_frame) = (row[5], row[6], row[7]);
        assert!(exact_mm >= 0.0 && cg_per_frame > 0.0, "{row:?}");
        // A looser tolerance stops the same solves sooner.
        if tolerance == 1e-2 {
            let tight = rows
                .iter()
                .find(|r| r[0] == row[0] && r[5] == 1e-5 && r[1] == row[1]);
            assert!(
                cg_per_frame < tight.unwrap()[7],
                "{row:?} against {tight:?}"
            );
        }
        let (noise, mean_mm) = (row[1], row[3]);
        if noise == 0.0 {
            assert_eq!(mean_mm, 0.0, "an unperturbed run strayed: {row:?}");
        } else {
            assert!(mean_mm > 0.1, "5 mm of noise moved nothing: {row:?}");
        }
    }
}

#[test]
fn bad_settings_are_refused_by_name() {
    for (flag, value) in [
        ("--substeps", "0"),
        ("--noise-mm", "-1"),
        ("--noise-mm", "nan"),
        ("--resolution", "1"),
        ("--cg-tolerances", "0"),
    ] {
        let setting = format!("{flag}={value}");
        clothfit(&["bench", "sensitivity", &setting, "--frames", "3"])
            .failure_mentioning(flag.trim_start_matches('-'));
    }
}
