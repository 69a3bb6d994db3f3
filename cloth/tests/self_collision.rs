//! Self-collision: folding a cloth in two, the layers cross each other without it and never
//! with it; with it the fold stays stable; without it the simulator is bit for bit what it
//! was before self-collision existed.
//!
//! Crossings are counted by testing every particle against every triangle in every step,
//! independently of the simulator's own tree.

use clothfit_cloth::dynamics::{ClothState, SelfCollisionParams, SimParams, Simulator, Substeps};
use clothfit_cloth::geometry::{closest_point_weights, Aabb, Bvh};
use clothfit_cloth::math::{Real, Vec3};
use clothfit_cloth::model::{ClothGrid, Fabric, Pose};
use clothfit_cloth::pipeline::simulate_frames;
use clothfit_cloth::synth::{lift_corner, LiftCornerParams};

/// Frames of the fold at 25 fps: lift, carry over, lower, rest.
mod state_hash;
use state_hash::fingerprint;

const FOLD_FRAMES: usize = 90;
/// Steps per frame, each taken as its own `advance_frame` so that every step can be examined.
const STEPS_PER_FRAME: usize = 4;
const FPS: Real = 25.0;
const GRAVITY: Vec3 = Vec3::new(0.0, -9.81, 0.0);

fn smoothstep(a: Real, b: Real, t: Real) -> Real {
    let s = ((t - a) / (b - a)).clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

/// Where the two corners of the v = 0 edge are at time `t`, s: lifted, carried over the
/// cloth and lowered to 3 cm above its far half, folding the cloth in two.
fn fold_corners(t: Real) -> [Vec3; 2] {
    let keys = [
        (0.0, Vec3::new(0.0, 0.0, 0.0)),
        (1.0, Vec3::new(0.0, 0.5, 0.25)),
        (2.0, Vec3::new(0.0, 0.4, 0.9)),
        (2.6, Vec3::new(0.0, 0.02, 0.95)),
    ];
    let mut p = keys[0].1;
    for w in keys.windows(2) {
        p += (w[1].1 - w[0].1) * smoothstep(w[0].0, w[1].0, t);
    }
    [p, p + Vec3::new(1.0, 0.0, 0.0)]
}

/// A 1 m cloth of `n × n` particles held at the corners of its v = 0 edge, one step per
/// `advance_frame`.
fn fold_simulator(n: usize, params: &SimParams) -> Simulator {
    let grid = ClothGrid::new(n, n, 1.0, 1.0);
    let driven = [grid.index(0, 0), grid.index(n - 1, 0)];
    let params = SimParams {
        substeps: Substeps::Fixed(1),
        ..*params
    };
    // A soft fabric, so that the cloth folds flat instead of standing up in a loop.
    let fabric = Fabric {
        bend: 0.001,
        friction: 0.8,
        ..Fabric::default()
    };
    Simulator::new(&grid, &fabric, &params, GRAVITY, &driven)
}

/// Runs the fold step by step, calling `after_step` with the positions before each step and
/// the simulator after it.
fn run_fold(sim: &mut Simulator, mut after_step: impl FnMut(&[Vec3], &Simulator)) {
    let dt = 1.0 / (FPS * STEPS_PER_FRAME as Real);
    let mut before = sim.state().positions.clone();
    for k in 1..=FOLD_FRAMES * STEPS_PER_FRAME {
        sim.advance_frame(dt, &fold_corners(k as Real * dt))
            .expect("the fold is stable");
        after_step(&before, sim);
        before.clone_from(&sim.state().positions);
    }
}

/// `(p − a) · ((b − a) × (c − a))`: zero when `p` is in the triangle's plane.
fn coplanarity(p: &Vec3, a: &Vec3, b: &Vec3, c: &Vec3) -> Real {
    (p - a).dot(&(b - a).cross(&(c - a)))
}

/// Vertex–triangle crossings in a step that moves every particle linearly from `x0` to `x1`:
/// pairs of a particle and a triangle it is not part of where the particle reaches or passes
/// the triangle's plane at a point inside it. Every pair is tested (no tree), so the count
/// does not depend on the code under test.
fn crossings(triangles: &[[u32; 3]], x0: &[Vec3], x1: &[Vec3]) -> Vec<(usize, [u32; 3])> {
    /// Samples per step of the coplanarity function; a sign change is then bisected.
    const SAMPLES: usize = 8;
    let at = |i: usize, s: Real| x0[i] + (x1[i] - x0[i]) * s;
    let swept = |i: usize| Aabb::around([x0[i], x1[i]]);
    let vertex_boxes: Vec<Aabb> = (0..x0.len()).map(swept).collect();
    let mut found = Vec::new();
    for t in triangles {
        let [a, b, c] = t.map(|i| i as usize);
        let tri_box = swept(a).union(&swept(b)).union(&swept(c)).inflated(1e-9);
        for (p, vb) in vertex_boxes.iter().enumerate() {
            if t.contains(&(p as u32)) || !vb.overlaps(&tri_box) {
                continue;
            }
            let f = |s: Real| coplanarity(&at(p, s), &at(a, s), &at(b, s), &at(c, s));
            let inside = |s: Real| {
                let (q, a, b, c) = (at(p, s), at(a, s), at(b, s), at(c, s));
                let w = closest_point_weights(&q, &a, &b, &c);
                (q - (a * w[0] + b * w[1] + c * w[2])).norm() < 1e-6
            };
            let crossed = (0..SAMPLES).any(|k| {
                let (mut lo, mut hi) = (
                    k as Real / SAMPLES as Real,
                    (k + 1) as Real / SAMPLES as Real,
                );
                let (f_lo, f_hi) = (f(lo), f(hi));
                if f_lo == 0.0 || f_lo * f_hi > 0.0 {
                    return false;
                }
                for _ in 0..50 {
                    let mid = 0.5 * (lo + hi);
                    if f(mid) * f_lo > 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                inside(hi)
            });
            if crossed {
                found.push((p, *t));
            }
        }
    }
    found
}

/// What a fold did.
#[derive(Debug)]
struct FoldReport {
    crossings: usize,
    /// Steps with at least one crossing.
    crossing_steps: usize,
    max_speed: Real,
    max_energy: Real,
    final_energy: Real,
    /// Particle–triangle pairs closer than a quarter of the thickness at the end.
    close_at_end: usize,
    /// Fastest particle after the last step, m/s.
    final_speed: Real,
    state: ClothState,
}

fn fold(n: usize, self_collision: Option<SelfCollisionParams>) -> FoldReport {
    let params = SimParams {
        self_collision,
        ..SimParams::default()
    };
    let mut sim = fold_simulator(n, &params);
    let triangles = sim.grid().triangles();
    let (mut total, mut steps, mut max_speed, mut max_energy) = (0, 0, 0.0 as Real, Real::MIN);
    run_fold(&mut sim, |before, s| {
        let x = &s.state().positions;
        let c = crossings(&triangles, before, x).len();
        total += c;
        steps += usize::from(c > 0);
        let speed = s
            .state()
            .velocities
            .iter()
            .map(|v| v.norm())
            .fold(0.0, Real::max);
        max_speed = max_speed.max(speed);
        max_energy = max_energy.max(s.energy());
    });
    let x = &sim.state().positions;
    let h = SelfCollisionParams::default().thickness;
    let mut pairs = Vec::new();
    Bvh::over_triangles(&triangles, x).vertex_triangle_pairs(&triangles, x, 0.25 * h, &mut pairs);
    FoldReport {
        crossings: total,
        crossing_steps: steps,
        max_speed,
        max_energy,
        final_energy: sim.energy(),
        close_at_end: pairs.len(),
        final_speed: sim
            .state()
            .velocities
            .iter()
            .map(|v| v.norm())
            .fold(0.0, Real::max),
        state: sim.state().clone(),
    }
}

/// Fingerprints of runs with self-collision off: the fold at 12×12 and 20×20. They were
/// taken again when ground friction moved into the solve, when the multigrid's coarse levels
/// took the friction, when the friction's tangential speed became a square root instead of
/// the C library's `hypot`, and when the default CG tolerance became 3e-4; until then they
/// were those of the simulator before self-collision existed (commit 2691d87).
const BEFORE_SELF_COLLISION: [(usize, u64); 2] =
    [(12, 0x7627_a9ea_82d7_32d6), (20, 0x2678_186a_f2c3_f6a2)];

/// The same for the positions after all 100 frames of the lift-corner preset.
const LIFT_CORNER_BEFORE: u64 = 0xfde3_6479_19d9_3221;

#[test]
fn self_collision_off_is_bit_identical_to_before() {
    for (n, expected) in BEFORE_SELF_COLLISION {
        let mut sim = fold_simulator(n, &SimParams::default());
        run_fold(&mut sim, |_, _| {});
        let got = fingerprint(sim.state());
        assert_eq!(got, expected, "{n}×{n}: {got:#x}, before {expected:#x}");
        assert_eq!(sim.counters().self_collision_pairs, 0);
    }
    let synth = lift_corner(&LiftCornerParams::default()).expect("valid cameras");
    assert_eq!(synth.scene.sim.self_collision, None, "off by default");
    let frames = simulate_frames(&synth.scene, &synth.fabric, &Pose::default(), &synth.driven)
        .expect("the preset is stable");
    let last = ClothState::at_rest(frames.last().expect("100 frames").clone());
    assert_eq!(fingerprint(&last), LIFT_CORNER_BEFORE);
}

/// Folding the cloth in two lays one layer onto the other. Without self-collision the top
/// layer falls through the bottom one onto the ground; with it, no particle crosses a
/// triangle in any step and the layers end the fold apart.
#[test]
fn folding_crosses_the_layers_without_self_collision_and_never_with_it() {
    for n in [12, 20] {
        let off = fold(n, None);
        let on = fold(n, Some(SelfCollisionParams::default()));
        println!(
            "{n}×{n}: crossings {} in {} steps without, {} in {} steps with; pairs closer \
             than h/4 at the end {} without, {} with",
            off.crossings,
            off.crossing_steps,
            on.crossings,
            on.crossing_steps,
            off.close_at_end,
            on.close_at_end
        );
        assert!(
            off.crossings >= 100,
            "{n}×{n}: only {} crossings without",
            off.crossings
        );
        assert!(
            off.close_at_end >= 100,
            "{n}×{n}: layers apart without: {}",
            off.close_at_end
        );
        assert_eq!(on.crossings, 0, "{n}×{n}: crossings with self-collision");
        assert_eq!(on.close_at_end, 0, "{n}×{n}: layers pressed together");
    }
}

/// The fold with self-collision stays finite (every step succeeded), no particle moves
/// faster than without it, the energy stays within twice its peak without it, and the
/// cloth comes to rest.
#[test]
fn the_fold_with_self_collision_is_stable() {
    let off = fold(20, None);
    let on = fold(20, Some(SelfCollisionParams::default()));
    println!(
        "max speed {:.3} / {:.3} m/s, peak energy {:.4} / {:.4} J, final {:.4} / {:.4} J, \
         final speed {:.4} m/s (off / on)",
        off.max_speed,
        on.max_speed,
        off.max_energy,
        on.max_energy,
        off.final_energy,
        on.final_energy,
        on.final_speed
    );
    assert!(on
        .state
        .positions
        .iter()
        .all(|p| p.iter().all(|c| c.is_finite())));
    assert!(
        on.max_speed <= 1.05 * off.max_speed,
        "speed {} vs {}",
        on.max_speed,
        off.max_speed
    );
    assert!(
        on.max_energy <= 2.0 * off.max_energy,
        "energy {} vs {}",
        on.max_energy,
        off.max_energy
    );
    // At rest the layers lie a thickness or so apart: a little more potential energy.
    assert!(
        (on.final_energy - off.final_energy).abs() < 0.05,
        "final energy {} vs {}",
        on.final_energy,
        off.final_energy
    );
    assert!(
        on.final_speed < 0.1,
        "still moving at {} m/s",
        on.final_speed
    );
}

/// The lift-corner preset lowers its corner across the cloth. Its driven corner lands on the
/// lower layer, which no contact can move it off, so a few crossings there remain; every other
/// crossing is gone.
#[test]
fn the_lift_corner_preset_crosses_itself_far_less_with_self_collision() {
    let synth = lift_corner(&LiftCornerParams::default()).expect("valid cameras");
    let run = |self_collision| {
        let params = SimParams {
            substeps: Substeps::Fixed(1),
            self_collision,
            ..synth.scene.sim
        };
        let driven: Vec<usize> = synth.scene.driven.iter().map(|d| d.index).collect();
        let mut sim = Simulator::new(
            &synth.scene.grid,
            &synth.fabric,
            &params,
            synth.scene.gravity,
            &driven,
        );
        let triangles = sim.grid().triangles();
        let dt = 1.0 / (synth.scene.fps * STEPS_PER_FRAME as Real);
        let mut found = Vec::new();
        for frame in synth.driven.windows(2) {
            let (a, b) = (frame[0][0], frame[1][0]);
            for k in 1..=STEPS_PER_FRAME {
                let before = sim.state().positions.clone();
                let s = k as Real / STEPS_PER_FRAME as Real;
                sim.advance_frame(dt, &[a + (b - a) * s])
                    .expect("the preset is stable");
                found.extend(crossings(&triangles, &before, &sim.state().positions));
            }
        }
        found
    };
    let (off, on) = (run(None), run(Some(SelfCollisionParams::default())));
    println!(
        "lift-corner crossings: {} without self-collision, {} with: {on:?}",
        off.len(),
        on.len()
    );
    assert!(off.len() >= 20, "only {} crossings without", off.len());
    assert!(on.len() <= 4, "{} crossings with self-collision", on.len());
    // The driven corner is particle 0.
    assert!(
        on.iter().all(|(p, t)| *p == 0 || t.contains(&0)),
        "crossings away from the driven corner: {on:?}"
    );
}

/// While the cloth is lifted and no layers meet, self-collision finds candidate pairs but
/// gives no impulse, and the run is bit for bit the run without it.
#[test]
fn self_collision_without_contacts_changes_nothing() {
    let states = [None, Some(SelfCollisionParams::default())].map(|self_collision| {
        let params = SimParams {
            self_collision,
            ..SimParams::default()
        };
        let mut sim = fold_simulator(20, &params);
        let dt = 1.0 / (FPS * STEPS_PER_FRAME as Real);
        // The first 1.6 s: lifting and carrying, the cloth hanging free.
        for k in 1..=40 * STEPS_PER_FRAME {
            sim.advance_frame(dt, &fold_corners(k as Real * dt))
                .expect("stable");
        }
        (fingerprint(sim.state()), sim.counters())
    });
    let (off, on) = (&states[0], &states[1]);
    assert!(on.1.self_collision_pairs > 0, "no candidates examined");
    assert_eq!(on.1.self_collision_impulses, 0);
    assert_eq!(off.0, on.0, "{:#x} with, {:#x} without", on.0, off.0);
}
