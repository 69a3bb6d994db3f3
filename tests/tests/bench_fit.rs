//! `clothfit bench fit` on a small scene: the print variants fit the scene with the fit
//! cameras' prints, and every variant asked for is in the CSV.

use clothfit_tests::clothfit;

#[test]
fn the_print_variants_fit_the_printed_scene() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("fit.csv");
    let run = clothfit(&[
        "bench",
        "fit",
        "--resolution",
        "4",
        "--frames",
        "5",
        "--max-evaluations",
        "2",
        "--variants",
        "default,print,print in the search",
        "--csv",
        csv.to_str().unwrap(),
    ])
    .success();
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let names: Vec<&str> = rows.iter().map(|r| r[0]).collect();
    assert_eq!(names, ["default", "print", "print in the search"], "{text}");
    // Scored with the print, the fits over every frame search other motions: the simulations
    // (column 4) differ from the plain scene's.
    let simulations: Vec<u64> = rows.iter().map(|r| r[4].parse().unwrap()).collect();
    assert_ne!(simulations[0], simulations[1], "{}", run.stdout());
    assert_ne!(simulations[1], simulations[2], "{}", run.stdout());
}
