//! Cost of simulating 1 s (25 frames at 25 fps, default `SimParams`: 4 substeps, CG tolerance
//! 1e-5) of the lift-corner scene — the second of its four seconds, where the corner rises
//! fastest and the cloth leaves the ground — for grids of 10×10 to 80×80 particles. Prints the
//! solver's work counters once per grid, outside timing.

use std::hint::black_box;
use std::time::Duration;

use clothfit_cloth::dynamics::{ClothState, SimError};
use clothfit_cloth::model::Pose;
use clothfit_cloth::pipeline::ForwardRun;
use clothfit_cloth::scene::InitialPose;
use clothfit_cloth::synth::{lift_corner, LiftCornerParams, SynthScene};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

const GRIDS: [usize; 4] = [10, 20, 40, 80];

/// First frame of the simulated second within the standard 100-frame clip.
const START: usize = 25;

/// The lift-corner scene cut to frames 25..=50, starting from the state the full clip reaches
/// at frame 25 (that state is computed here, outside timing).
fn scene(n: usize) -> (SynthScene, ClothState) {
    let mut synth = lift_corner(&LiftCornerParams {
        resolution: n,
        ..Default::default()
    })
    .expect("the lift-corner cameras are valid");
    let pose = initial_pose(&synth);
    let mut run = ForwardRun::new(&synth.scene, &synth.fabric, &pose);
    for targets in &synth.driven[1..=START] {
        run.advance(targets).expect("the first second is stable");
    }
    synth.driven = synth.driven[START..=START + 25].to_vec();
    synth.scene.frames = 26;
    (synth, run.state().clone())
}

/// The lift-corner scene starts flat in a known pose.
fn initial_pose(synth: &SynthScene) -> Pose {
    match synth.scene.initial {
        InitialPose::Known(pose) => pose,
        _ => Pose::default(),
    }
}

/// Simulates the second from `start`; returns the run for its state and counters.
fn run_second(synth: &SynthScene, start: &ClothState) -> Result<ForwardRun, SimError> {
    let mut run = ForwardRun::new(&synth.scene, &synth.fabric, &initial_pose(synth));
    run.restore(0, start);
    for targets in &synth.driven[1..] {
        run.advance(targets)?;
    }
    Ok(run)
}

fn simulate(c: &mut Criterion) {
    let mut group = c.benchmark_group("simulate_1s");
    for n in GRIDS {
        let (synth, start) = scene(n);
        let run = run_second(&synth, &start).expect("the second second is stable");
        let k = run.simulator().counters();
        eprintln!(
            "{n}x{n}: steps {} solves {} cg_iterations {} ({:.1}/solve) unconverged {} newton {}",
            k.steps,
            k.solves,
            k.cg_iterations,
            k.cg_iterations as f64 / k.solves.max(1) as f64,
            k.unconverged,
            k.newton_iterations,
        );
        // The large grids take a second or more per run; a handful of samples is enough.
        let samples = if n >= 40 { 10 } else { 20 };
        group.sample_size(samples);
        group.measurement_time(Duration::from_secs(if n >= 40 { 15 } else { 5 }));
        group.bench_with_input(
            BenchmarkId::from_parameter(format!("{n}x{n}")),
            &n,
            |b, _| {
                b.iter(|| {
                    let run = run_second(&synth, &start).expect("stable");
                    // The corner ends where it was driven, and nothing blew up.
                    let last = &run.state().positions;
                    let target = synth.driven.last().expect("26 frames")[0];
                    assert!((last[0] - target).norm() < 1e-9, "corner off its target");
                    assert!(last.iter().all(|p| p.iter().all(|v| v.is_finite())));
                    black_box(run)
                })
            },
        );
    }
    group.finish();
}

criterion_group!(benches, simulate);
criterion_main!(benches);
