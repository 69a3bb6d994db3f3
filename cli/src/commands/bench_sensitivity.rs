//! `clothfit bench sensitivity`: how far the lift-corner cloth strays when its driven motion is
//! perturbed by a few millimetres, for each number of substeps. A fit that matches the corner
//! to within the image's resolution can follow the cloth only where this stays small.

use anyhow::{Context, Result};
use clothfit_cloth::dynamics::Substeps;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::Pose;
use clothfit_cloth::pipeline::simulate_frames;
use clothfit_cloth::synth::{lift_corner, LiftCornerParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::accuracy::{mean, vertex_error};
use crate::args::BenchSensitivityArgs;

pub fn run(args: &BenchSensitivityArgs) -> Result<()> {
    anyhow::ensure!(args.resolution >= 2, "--resolution must be at least 2");
    anyhow::ensure!(args.frames >= 2, "--frames must be at least 2");
    if let Some(bad) = args
        .noise_mm
        .iter()
        .find(|s| !(s.is_finite() && **s >= 0.0))
    {
        anyhow::bail!("--noise-mm: {bad} is not a finite, non-negative deviation");
    }
    let params = LiftCornerParams {
        resolution: args.resolution,
        frames: args.frames,
        ..LiftCornerParams::default()
    };
    let mut synth = lift_corner(&params).context("building the synthetic scene")?;
    let grid = synth.scene.grid.clone();
    println!(
        "lift-corner {n}×{n}, {} frames, true fabric; corner perturbed by Gaussian noise on \
         every frame, {} seeds; mean vertex distance to the unperturbed run over all frames",
        args.frames,
        args.seeds,
        n = args.resolution
    );
    println!(
        "{:>9} {:>9} {:>10} {:>10} {:>10}  per seed, mm",
        "substeps", "noise mm", "median mm", "max mm", "last mm"
    );
    let mut csv = vec!["substeps,noise_mm,seed,mean_vertex_mm,last_frame_vertex_mm".to_string()];
    for &substeps in &args.substeps {
        synth.scene.sim.substeps = Substeps::Fixed(substeps);
        let simulate = |driven: &[Vec<Vec3>]| {
            simulate_frames(&synth.scene, &synth.fabric, &Pose::default(), driven)
                .with_context(|| format!("simulating with {substeps} substeps"))
        };
        let reference = simulate(&synth.driven)?;
        for &noise_mm in &args.noise_mm {
            let mut per_seed = Vec::new();
            let mut last = Vec::new();
            for seed in 1..=u64::from(args.seeds) {
                let driven = perturbed(&synth.driven, noise_mm / 1000.0, seed);
                let run = simulate(&driven)?;
                let distances: Vec<f64> = run
                    .iter()
                    .zip(&reference)
                    .map(|(a, b)| vertex_error(&grid, a, &grid, b))
                    .collect();
                let mean_mm = 1000.0 * mean(&distances);
                let last_mm = 1000.0 * distances.last().copied().unwrap_or(0.0);
                csv.push(format!(
                    "{substeps},{noise_mm},{seed},{mean_mm:.3},{last_mm:.3}"
                ));
                per_seed.push(mean_mm);
                last.push(last_mm);
            }
            let list: Vec<String> = per_seed.iter().map(|d| format!("{d:.1}")).collect();
            println!(
                "{substeps:>9} {noise_mm:>9} {:>10.1} {:>10.1} {:>10.1}  {}",
                median(&per_seed),
                per_seed.iter().copied().fold(0.0, f64::max),
                median(&last),
                list.join(" ")
            );
        }
    }
    super::bench::write_csv(args.csv.as_deref(), &csv)
}

/// `driven` with independent Gaussian noise of deviation `sigma`, m, on every coordinate of
/// every frame after the first, kept on or above the ground.
fn perturbed(driven: &[Vec<Vec3>], sigma: f64, seed: u64) -> Vec<Vec<Vec3>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut gauss = move || {
        // Box–Muller; 1 − u keeps the logarithm finite.
        let (u, v): (f64, f64) = (rng.gen(), rng.gen());
        (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    driven
        .iter()
        .enumerate()
        .map(|(frame, points)| {
            points
                .iter()
                .map(|p| {
                    if frame == 0 {
                        return *p;
                    }
                    let q = p + Vec3::new(gauss(), gauss(), gauss()) * sigma;
                    Vec3::new(q.x, q.y.max(0.0), q.z)
                })
                .collect()
        })
        .collect()
}

fn median(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    match sorted.len() {
        0 => 0.0,
        n if n % 2 == 1 => sorted[n / 2],
        n => 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_leaves_frame_zero_and_the_ground_alone_and_repeats_per_seed() {
        let driven = vec![vec![Vec3::zeros()]; 50];
        let a = perturbed(&driven, 0.002, 7);
        assert_eq!(a, perturbed(&driven, 0.002, 7));
        assert_ne!(a, perturbed(&driven, 0.002, 8));
        assert_eq!(a[0][0], Vec3::zeros());
        assert!(a.iter().all(|f| f[0].y >= 0.0));
        let spread = mean(&a[1..].iter().map(|f| f[0].x.abs()).collect::<Vec<_>>());
        // E|x| = σ √(2/π) ≈ 1.6 mm for σ = 2 mm.
        assert!((0.0008..0.0025).contains(&spread), "{spread}");
    }

    #[test]
    fn median_of_odd_even_and_empty() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(median(&[]), 0.0);
    }
}
