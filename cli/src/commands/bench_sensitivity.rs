//! `clothfit bench sensitivity`: how far the lift-corner cloth strays when its driven motion is
//! perturbed by a few millimetres, for each number of substeps and linear-solver tolerance, and
//! how far each tolerance's run lies from a solve to near machine precision. A fit that matches
//! the corner to within the image's resolution can follow the cloth only where this stays small.

use std::time::Instant;

use anyhow::{Context, Result};
use clothfit_cloth::dynamics::Substeps;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{ClothGrid, Fabric, Pose};
use clothfit_cloth::pipeline::ForwardRun;
use clothfit_cloth::scene::Scene;
use clothfit_cloth::synth::{lift_corner, LiftCornerParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::accuracy::{mean, vertex_error};
use crate::args::BenchSensitivityArgs;

/// The solver tolerance of the run each tolerance's run is compared with: near the precision
/// the Jacobi-norm residual of a 20×20 step reaches.
const REFERENCE_TOLERANCE: f64 = 1e-10;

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
         every frame, {} seeds; mean vertex distance to the unperturbed run over all frames \
         (exact: the unperturbed run's from one solved to {REFERENCE_TOLERANCE:e})",
        args.frames,
        args.seeds,
        n = args.resolution
    );
    println!(
        "{:>9} {:>7} {:>9} {:>10} {:>10} {:>10} {:>10} {:>10} {:>9}  per seed, mm",
        "substeps",
        "cg tol",
        "noise mm",
        "median mm",
        "max mm",
        "last mm",
        "exact mm",
        "CG/frame",
        "ms/frame"
    );
    // New columns are appended, so that readers of the older CSV go on working.
    let mut csv = vec![
        "substeps,noise_mm,seed,mean_vertex_mm,last_frame_vertex_mm,cg_tolerance,\
         exact_vertex_mm,cg_iterations_per_frame,ms_per_frame"
            .to_string(),
    ];
    for &substeps in &args.substeps {
        synth.scene.sim.substeps = Substeps::Fixed(substeps);
        synth.scene.sim.cg_tolerance = REFERENCE_TOLERANCE;
        let exact = simulate(&synth.scene, &synth.fabric, &synth.driven)?;
        for &tolerance in &args.cg_tolerances {
            synth.scene.sim.cg_tolerance = tolerance;
            let reference = simulate(&synth.scene, &synth.fabric, &synth.driven)?;
            let exact_mm = distances(&grid, &reference, &exact).mean_mm;
            for &noise_mm in &args.noise_mm {
                let mut per_seed = Vec::new();
                let mut work = Work::default();
                for seed in 1..=u64::from(args.seeds) {
                    let driven = perturbed(&synth.driven, noise_mm / 1000.0, seed);
                    let run = simulate(&synth.scene, &synth.fabric, &driven)?;
                    per_seed.push(distances(&grid, &run, &reference));
                    work.add(&run.work);
                }
                let (cg_per_frame, ms_per_frame) = work.per_frame();
                for (seed, d) in (1..).zip(&per_seed) {
                    csv.push(format!(
                        "{substeps},{noise_mm},{seed},{:.3},{:.3},{tolerance:e},{exact_mm:.3},\
                         {cg_per_frame:.1},{ms_per_frame:.3}",
                        d.mean_mm, d.last_mm
                    ));
                }
                let means: Vec<f64> = per_seed.iter().map(|d| d.mean_mm).collect();
                let last: Vec<f64> = per_seed.iter().map(|d| d.last_mm).collect();
                let list: Vec<String> = means.iter().map(|d| format!("{d:.1}")).collect();
                println!(
                    "{substeps:>9} {tolerance:>7.0e} {noise_mm:>9} {:>10.1} {:>10.1} {:>10.1} \
                     {exact_mm:>10.1} {cg_per_frame:>10.1} {ms_per_frame:>9.2}  {}",
                    median(&means),
                    means.iter().copied().fold(0.0, f64::max),
                    median(&last),
                    list.join(" ")
                );
            }
        }
    }
    super::bench::write_csv(args.csv.as_deref(), &csv)
}

/// A forward run's frames and what they cost.
struct Run {
    frames: Vec<Vec<Vec3>>,
    work: Work,
}

/// Simulated frames, CG iterations and seconds, summed over runs.
#[derive(Clone, Copy, Default)]
struct Work {
    frames: u64,
    cg_iterations: u64,
    seconds: f64,
}

impl Work {
    fn add(&mut self, other: &Work) {
        self.frames += other.frames;
        self.cg_iterations += other.cg_iterations;
        self.seconds += other.seconds;
    }

    /// CG iterations and milliseconds per simulated frame.
    fn per_frame(&self) -> (f64, f64) {
        let frames = self.frames.max(1) as f64;
        (
            self.cg_iterations as f64 / frames,
            1000.0 * self.seconds / frames,
        )
    }
}

/// The scene's cloth made of `fabric`, driven along `driven` from rest.
fn simulate(scene: &Scene, fabric: &Fabric, driven: &[Vec<Vec3>]) -> Result<Run> {
    let tolerance = scene.sim.cg_tolerance;
    let start = Instant::now();
    let mut run = ForwardRun::new(scene, fabric, &Pose::default());
    let mut frames = vec![run.state().positions.clone()];
    for targets in driven.iter().take(scene.frames as usize).skip(1) {
        run.advance(targets)
            .with_context(|| format!("simulating at CG tolerance {tolerance:e}"))?;
        frames.push(run.state().positions.clone());
    }
    let work = Work {
        frames: frames.len() as u64 - 1,
        cg_iterations: run.simulator().counters().cg_iterations,
        seconds: start.elapsed().as_secs_f64(),
    };
    Ok(Run { frames, work })
}

/// Mean and last-frame vertex distance between two runs, mm.
struct Distance {
    mean_mm: f64,
    last_mm: f64,
}

fn distances(grid: &ClothGrid, run: &Run, reference: &Run) -> Distance {
    let per_frame: Vec<f64> = run
        .frames
        .iter()
        .zip(&reference.frames)
        .map(|(a, b)| vertex_error(grid, a, grid, b))
        .collect();
    Distance {
        mean_mm: 1000.0 * mean(&per_frame),
        last_mm: 1000.0 * per_frame.last().copied().unwrap_or(0.0),
    }
}

/// `driven` with independent Gaussian noise of deviation `sigma`, m, on every coordinate of
/// every frame after the first, kept on or above the ground.
fn perturbed(driven: &[Vec<Vec3>], sigma: f64, seed: u64) -> Vec<Vec<Vec3>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut gauss = move || {
        // Box–Muller; 1 − u keeps the logarithm finite.
        let (u, v): (f64, f64) = (rng.gen(), rng.gen());
        (-2.0 * libm::log(1.0 - u)).sqrt() * libm::cos(std::f64::consts::TAU * v)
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
