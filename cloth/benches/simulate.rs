//! Cost of simulating 1 s (25 frames at 25 fps, default `SimParams`: 4 substeps, CG tolerance
//! 1e-5) of the lift-corner scene, a 1 m cloth lifted and swung by one corner, for grids of
//! 10×10 to 80×80 particles. Prints the solver's work counters once per grid, outside timing.

use std::hint::black_box;
use std::time::Duration;

use clothfit_cloth::dynamics::SimError;
use clothfit_cloth::model::Pose;
use clothfit_cloth::pipeline::{simulate_frames, ForwardRun};
use clothfit_cloth::scene::InitialPose;
use clothfit_cloth::synth::{lift_corner, LiftCornerParams, SynthScene};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

const GRIDS: [usize; 4] = [10, 20, 40, 80];

fn scene(n: usize) -> SynthScene {
    lift_corner(&LiftCornerParams {
        resolution: n,
        frames: 26,
        ..Default::default()
    })
    .expect("the lift-corner cameras are valid")
}

/// The lift-corner scene starts flat in a known pose.
fn initial_pose(synth: &SynthScene) -> Pose {
    match synth.scene.initial {
        InitialPose::Known(pose) => pose,
        _ => Pose::default(),
    }
}

/// Runs the scene once through `ForwardRun` to report the work the solver did and how the run
/// ended (a grid may diverge under the default parameters; the timed runs must end the same
/// way).
fn print_counters(n: usize, synth: &SynthScene) -> Result<(), SimError> {
    let pose = initial_pose(synth);
    let mut run = ForwardRun::new(&synth.scene, &synth.fabric, &pose);
    let outcome = synth
        .driven
        .iter()
        .skip(1)
        .try_for_each(|targets| run.advance(targets));
    let c = run.simulator().counters();
    eprintln!(
        "{n}x{n}: steps {} solves {} cg_iterations {} ({:.1}/solve) unconverged {} newton {} -> {}",
        c.steps,
        c.solves,
        c.cg_iterations,
        c.cg_iterations as f64 / c.solves.max(1) as f64,
        c.unconverged,
        c.newton_iterations,
        match &outcome {
            Ok(()) => "ok".to_string(),
            Err(e) => e.to_string(),
        }
    );
    outcome
}

fn simulate(c: &mut Criterion) {
    let mut group = c.benchmark_group("simulate_1s");
    for n in GRIDS {
        let synth = scene(n);
        let pose = initial_pose(&synth);
        let expected = print_counters(n, &synth);
        // The large grids take a second or more per run; a handful of samples is enough.
        let samples = if n >= 40 { 10 } else { 20 };
        group.sample_size(samples);
        group.measurement_time(Duration::from_secs(if n >= 40 { 15 } else { 5 }));
        group.bench_with_input(
            BenchmarkId::from_parameter(format!("{n}x{n}")),
            &n,
            |b, _| {
                b.iter(|| {
                    let result = simulate_frames(&synth.scene, &synth.fabric, &pose, &synth.driven);
                    match (&result, &expected) {
                        (Ok(frames), Ok(())) => {
                            // The corner ends where it was driven, and nothing blew up.
                            let last = frames.last().expect("26 frames");
                            let target = synth.driven.last().expect("26 frames")[0];
                            assert!((last[0] - target).norm() < 1e-9, "corner off its target");
                            assert!(last.iter().all(|p| p.iter().all(|v| v.is_finite())));
                        }
                        (Err(e), Err(first)) => assert_eq!(e, first, "a different divergence"),
                        _ => panic!("the timed run ended unlike the first: {:?}", result.err()),
                    }
                    black_box(result)
                })
            },
        );
    }
    group.finish();
}

criterion_group!(benches, simulate);
criterion_main!(benches);
