//! Cost of simulating 1 s (25 frames at 25 fps, default `SimParams`: 4 substeps, CG tolerance
//! 3e-4) of the lift-corner scene — the second of its four seconds, where the corner rises
//! fastest and the cloth leaves the ground — for grids of 10×10 to 80×80 particles. Prints the
//! solver's work counters once per grid, outside timing.
//!
//! `simulate_clip`: the whole 4 s clip from rest at 20×20 and 40×40, every phase a fit's
//! frame searches simulate (the second above is the one where the cloth slides most).
//!
//! `attract`: the cost of attractors, as one frame of that second on the 20×20 grid with no
//! attractors and with 50 of each law, their markers 1 cm off where the frame takes the cloth,
//! with 50 that do not pull (stiffness 0), whose cost is the attractors' bookkeeping alone,
//! and with 700 reciprocal ones, as many as Lucas–Kanade tracks give a frame of that scene.
//!
//! `self_collision`: the cost of self-collision, as one frame of the full 20×20 lift-corner
//! clip with it off and on (default 5 mm thickness), from the state the clip reaches with it
//! on: frame 26, where the corner rises and no layers meet, and frame 85, where the corner is
//! lowered across the cloth and the layers lie on each other. Prints the contact counters.

use std::hint::black_box;
use std::time::Duration;

use clothfit_cloth::dynamics::{
    AttractionLaw, Attractor, AttractorTarget, ClothState, SelfCollisionParams, SimError,
    SimParams, Simulator,
};
use clothfit_cloth::math::Vec3;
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

/// Grids of the whole-clip bench.
const CLIP_GRIDS: [usize; 2] = [20, 40];

/// The whole 4 s clip from rest, as a fit's frame searches cover it: the cloth resting and
/// held by friction, lifted, swung and lowered.
fn simulate_clip(c: &mut Criterion) {
    let mut group = c.benchmark_group("simulate_clip");
    for n in CLIP_GRIDS {
        let synth = lift_corner(&LiftCornerParams {
            resolution: n,
            ..Default::default()
        })
        .expect("the lift-corner cameras are valid");
        let run_clip = || -> Result<ForwardRun, SimError> {
            let mut run = ForwardRun::new(&synth.scene, &synth.fabric, &initial_pose(&synth));
            for targets in &synth.driven[1..] {
                run.advance(targets)?;
            }
            Ok(run)
        };
        let k = run_clip()
            .expect("the clip is stable")
            .simulator()
            .counters();
        eprintln!(
            "{n}x{n} clip: steps {} solves {} cg_iterations {} ({:.1}/solve) newton {}",
            k.steps,
            k.solves,
            k.cg_iterations,
            k.cg_iterations as f64 / k.solves.max(1) as f64,
            k.newton_iterations,
        );
        group.sample_size(10);
        group.measurement_time(Duration::from_secs(if n >= 40 { 30 } else { 8 }));
        group.bench_with_input(
            BenchmarkId::from_parameter(format!("{n}x{n}")),
            &n,
            |b, _| b.iter(|| black_box(run_clip().expect("stable"))),
        );
    }
    group.finish();
}

/// Attractors in the attract bench.
const ATTRACTORS: usize = 50;
/// Attractors in its busiest case.
const MANY_ATTRACTORS: usize = 700;

/// `count` attractors of `law` spread over the triangles, each 1 cm off its surface point in
/// `x`.
fn spread_attractors(
    synth: &SynthScene,
    x: &[Vec3],
    law: AttractionLaw,
    stiffness: f64,
    count: usize,
) -> Vec<Attractor> {
    let triangles = synth.scene.grid.triangles();
    (0..count)
        .map(|k| {
            let probe = Attractor::new(
                triangles[k * triangles.len() / count],
                [0.2, 0.3, 0.5],
                AttractorTarget::Point(Vec3::zeros()),
                law,
                stiffness,
            );
            let marker = probe.surface_point(x) + Vec3::new(0.006, 0.008, 0.0);
            Attractor {
                target: AttractorTarget::Point(marker),
                ..probe
            }
        })
        .collect()
}

fn attract(c: &mut Criterion) {
    let (synth, start) = scene(20);
    let dt = 1.0 / synth.scene.fps;
    let targets = &synth.driven[1];
    let driven: Vec<usize> = synth.scene.driven.iter().map(|d| d.index).collect();
    let fresh = || {
        let mut sim = Simulator::new(
            &synth.scene.grid,
            &synth.fabric,
            &synth.scene.sim,
            synth.scene.gravity,
            &driven,
        );
        sim.set_state(&start);
        sim
    };
    // Where the frame takes the cloth with nothing pulling: the markers' reference.
    let mut reference = fresh();
    reference
        .advance_frame(dt, targets)
        .expect("the frame is stable");
    let x = reference.state().positions.clone();
    let cases = [
        ("none", Vec::new()),
        // No pull, so the same solver work as none: the difference is the attractors'
        // bookkeeping alone.
        (
            "linear_k0",
            spread_attractors(&synth, &x, AttractionLaw::Linear, 0.0, ATTRACTORS),
        ),
        (
            "linear",
            spread_attractors(&synth, &x, AttractionLaw::Linear, 100.0, ATTRACTORS),
        ),
        (
            "reciprocal",
            spread_attractors(&synth, &x, AttractionLaw::Reciprocal, 0.01, ATTRACTORS),
        ),
        (
            "reciprocal_700",
            spread_attractors(&synth, &x, AttractionLaw::Reciprocal, 0.01, MANY_ATTRACTORS),
        ),
        (
            "inverse_square",
            spread_attractors(&synth, &x, AttractionLaw::InverseSquare, 1e-4, ATTRACTORS),
        ),
    ];
    let mut group = c.benchmark_group("attract_20x20_frame");
    group.sample_size(50);
    for (name, attractors) in &cases {
        let mut sim = fresh();
        sim.set_attractors(attractors).expect("valid attractors");
        sim.advance_frame(dt, targets).expect("stable");
        let k = sim.counters();
        eprintln!(
            "{name} ({} attractors): steps {} solves {} cg_iterations {} newton {}",
            attractors.len(),
            k.steps,
            k.solves,
            k.cg_iterations,
            k.newton_iterations,
        );
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| {
                sim.set_state(&start);
                sim.set_attractors(attractors).expect("valid attractors");
                sim.advance_frame(dt, targets).expect("stable");
                let last = &sim.state().positions;
                assert!((last[driven[0]] - targets[0]).norm() < 1e-9);
                assert!(last.iter().all(|p| p.iter().all(|v| v.is_finite())));
                black_box(last.len())
            })
        });
    }
    group.finish();
}

/// Frames (of the 100-frame clip) whose advance the self-collision bench times.
const COLLISION_FRAMES: [usize; 2] = [26, 85];

fn self_collision(c: &mut Criterion) {
    let synth = lift_corner(&LiftCornerParams::default()).expect("valid cameras");
    let dt = 1.0 / synth.scene.fps;
    let driven: Vec<usize> = synth.scene.driven.iter().map(|d| d.index).collect();
    let with = |on: bool| SimParams {
        self_collision: on.then(SelfCollisionParams::default),
        ..synth.scene.sim
    };
    let fresh = |on: bool| {
        Simulator::new(
            &synth.scene.grid,
            &synth.fabric,
            &with(on),
            synth.scene.gravity,
            &driven,
        )
    };
    let mut group = c.benchmark_group("self_collision_20x20_frame");
    group.sample_size(50);
    for frame in COLLISION_FRAMES {
        // The clip with self-collision on up to the frame before, outside timing.
        let mut sim = fresh(true);
        for targets in &synth.driven[1..frame] {
            sim.advance_frame(dt, targets).expect("the clip is stable");
        }
        let start = sim.state().clone();
        let targets = &synth.driven[frame];
        for on in [false, true] {
            let mut sim = fresh(on);
            sim.set_state(&start);
            sim.advance_frame(dt, targets).expect("stable");
            let k = sim.counters();
            eprintln!(
                "frame {frame}, self-collision {on}: steps {} cg_iterations {} pairs {} impulses {} unresolved steps {}",
                k.steps,
                k.cg_iterations,
                k.self_collision_pairs,
                k.self_collision_impulses,
                k.self_collision_unresolved,
            );
            let name = format!("frame{frame}_{}", if on { "on" } else { "off" });
            group.bench_function(BenchmarkId::from_parameter(name), |b| {
                b.iter(|| {
                    sim.set_state(&start);
                    sim.advance_frame(dt, targets).expect("stable");
                    let last = &sim.state().positions;
                    assert!((last[driven[0]] - targets[0]).norm() < 1e-9);
                    assert!(last.iter().all(|p| p.iter().all(|v| v.is_finite())));
                    black_box(last.len())
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, simulate, simulate_clip, attract, self_collision);
criterion_main!(benches);
