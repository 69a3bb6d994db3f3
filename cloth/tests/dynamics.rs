//! Physical invariants of the simulator, each checked against a threshold with the measured
//! value printed on failure, and features compared on and off.

use clothfit_cloth::dynamics::{ClothState, Divergence, SimError, SimParams, Simulator, Substeps};
use clothfit_cloth::math::{Real, Vec3};
use clothfit_cloth::model::{ClothGrid, Fabric};

const FPS: Real = 25.0;
const DT: Real = 1.0 / FPS;
const GRAVITY: Vec3 = Vec3::new(0.0, -9.81, 0.0);

fn sim(n: usize, fabric: Fabric, driven: &[usize]) -> Simulator {
    let grid = ClothGrid::new(n, n, 1.0, 1.0);
    Simulator::new(&grid, &fabric, &SimParams::default(), GRAVITY, driven)
}

/// Lifts particle 0 (the corner) along a fixed path for `frames` frames.
fn lift_corner(s: &mut Simulator, frames: usize) {
    for f in 1..=frames {
        let t = f as Real * DT;
        let target = Vec3::new(0.2 * t, (0.8 * t).min(0.6), 0.1 * t);
        s.advance_frame(DT, &[target]).expect("lift stays stable");
    }
}

/// Puts the simulated cloth at rest `height` metres above where it is.
fn raise(s: &mut Simulator, height: Real) {
    let lifted: Vec<Vec3> = s
        .state()
        .positions
        .iter()
        .map(|p| p + Vec3::new(0.0, height, 0.0))
        .collect();
    s.set_state(&ClothState::at_rest(lifted));
}

fn max_displacement(a: &[Vec3], b: &[Vec3]) -> Real {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, Real::max)
}

#[test]
fn cloth_at_rest_on_the_ground_stays_put() {
    let mut s = sim(12, Fabric::default(), &[]);
    let start = s.state().positions.clone();
    for _ in 0..25 {
        s.advance_frame(DT, &[]).unwrap();
    }
    let moved = max_displacement(&start, &s.state().positions);
    assert!(moved < 1e-12, "resting cloth moved {moved} m");
}

#[test]
fn driven_point_reaches_its_target_exactly() {
    let grid = ClothGrid::new(8, 8, 1.0, 1.0);
    let corner = grid.index(7, 7);
    let mut s = Simulator::new(
        &grid,
        &Fabric::default(),
        &SimParams::default(),
        GRAVITY,
        &[corner],
    );
    let target = Vec3::new(1.1, 0.3, 0.9);
    s.advance_frame(DT, &[target]).unwrap();
    let err = (s.state().positions[corner] - target).norm();
    assert!(err < 1e-12, "driven point off by {err} m");
}

#[test]
fn dropped_cloth_lands_and_stays_above_the_ground() {
    let mut s = sim(10, Fabric::default(), &[]);
    raise(&mut s, 1.0);
    let mut lowest = Real::INFINITY;
    for _ in 0..50 {
        s.advance_frame(DT, &[]).unwrap();
        lowest = s
            .state()
            .positions
            .iter()
            .map(|p| p.y)
            .fold(lowest, Real::min);
    }
    assert!(
        lowest >= -1e-12,
        "a particle went {lowest} m below the ground"
    );
    let highest = s
        .state()
        .positions
        .iter()
        .map(|p| p.y)
        .fold(Real::MIN, Real::max);
    assert!(
        highest < 1e-3,
        "after 2 s the cloth should lie on the ground, top at {highest} m"
    );
}

/// An unstrained cloth in free fall follows backward Euler exactly: after k steps of h,
/// v = k g h and the drop is g h² k (k + 1) / 2.
#[test]
fn free_fall_follows_backward_euler() {
    let fabric = Fabric {
        damping: 0.0,
        ..Fabric::default()
    };
    let mut s = sim(6, fabric, &[]);
    raise(&mut s, 1.0);
    s.advance_frame(DT * 5.0, &[]).unwrap();
    let (h, k) = (DT * 5.0 / 4.0, 4.0);
    let expected = 1.0 - 9.81 * h * h * k * (k + 1.0) / 2.0;
    let y = s.state().positions[0].y;
    assert!((y - expected).abs() < 1e-9, "height {y} vs {expected}");
}

fn total_energy_after(fabric: Fabric, frames: usize) -> Real {
    let grid = ClothGrid::new(10, 10, 1.0, 1.0);
    let pins = [grid.index(0, 0), grid.index(9, 0)];
    let mut s = Simulator::new(&grid, &fabric, &SimParams::default(), GRAVITY, &pins);
    // Hang the cloth from two corners 1.2 m up, then let it swing.
    let up = |p: Vec3| p + Vec3::new(0.0, 1.2, 0.0);
    let start: Vec<Vec3> = s
        .state()
        .positions
        .iter()
        .map(|p| Vec3::new(p.x, 1.2, p.z))
        .collect();
    s.set_state(&ClothState::at_rest(start));
    let targets = [up(Vec3::zeros()), up(Vec3::new(1.0, 0.0, 0.0))];
    for _ in 0..frames {
        s.advance_frame(DT, &targets).unwrap();
    }
    s.energy()
}

#[test]
fn damping_removes_energy() {
    let undamped = total_energy_after(
        Fabric {
            damping: 0.0,
            ..Fabric::default()
        },
        50,
    );
    let damped = total_energy_after(
        Fabric {
            damping: 2.0,
            ..Fabric::default()
        },
        50,
    );
    assert!(
        damped < undamped - 1e-3,
        "damped {damped} J vs undamped {undamped} J"
    );
}

#[test]
fn air_drag_slows_a_fall() {
    let fall = |drag: Real| {
        let mut s = sim(
            8,
            Fabric {
                drag,
                ..Fabric::default()
            },
            &[],
        );
        raise(&mut s, 2.0);
        s.advance_frame(0.3, &[]).unwrap();
        s.state().positions[0].y
    };
    let (still_air, draggy) = (fall(0.0), fall(1.0));
    assert!(
        draggy > still_air + 0.05,
        "with drag at {draggy} m, without at {still_air} m"
    );
}

fn slide_distance(friction: Real) -> Real {
    let mut s = sim(
        8,
        Fabric {
            friction,
            ..Fabric::default()
        },
        &[],
    );
    let mut state = s.state().clone();
    state
        .velocities
        .iter_mut()
        .for_each(|v| *v = Vec3::new(1.0, 0.0, 0.0));
    s.set_state(&state);
    for _ in 0..25 {
        s.advance_frame(DT, &[]).unwrap();
    }
    s.state().positions[0].x
}

#[test]
fn friction_stops_a_sliding_cloth() {
    let (slippery, grippy) = (slide_distance(0.0), slide_distance(0.5));
    assert!(
        slippery > 0.9,
        "frictionless cloth slid only {slippery} m in 1 s at 1 m/s"
    );
    // μ g = 4.9 m/s² stops 1 m/s in 0.2 s after about v²/(2 μ g) = 0.1 m.
    assert!(
        (grippy - 0.102).abs() < 0.03,
        "cloth with μ = 0.5 slid {grippy} m"
    );
}

/// The same fabric sags by nearly the same amount at every resolution.
#[test]
fn hanging_sag_is_resolution_independent() {
    let sag = |n: usize| {
        let grid = ClothGrid::new(n, n, 1.0, 1.0);
        let fabric = Fabric {
            stretch: 200.0,
            damping: 2.0,
            ..Fabric::default()
        };
        let pins = [grid.index(0, 0), grid.index(n - 1, 0)];
        let mut s = Simulator::new(&grid, &fabric, &SimParams::default(), GRAVITY, &pins);
        let start: Vec<Vec3> = s
            .state()
            .positions
            .iter()
            .map(|p| Vec3::new(p.x, 1.5, p.z))
            .collect();
        s.set_state(&ClothState::at_rest(start));
        let targets = [Vec3::new(0.0, 1.5, 0.0), Vec3::new(1.0, 1.5, 0.0)];
        for _ in 0..75 {
            s.advance_frame(DT, &targets).unwrap();
        }
        // Lowest point of the far edge.
        (0..n)
            .map(|i| s.state().positions[grid.index(i, n - 1)].y)
            .fold(Real::MAX, Real::min)
    };
    let reference = sag(41);
    for n in [11, 21] {
        let y = sag(n);
        assert!(
            (y - reference).abs() < 0.02,
            "{n}×{n}: far edge at {y} m, 41×41 at {reference} m"
        );
    }
}

/// A frame's result depends only on the state it starts from, not on what ran before: the
/// fit relies on this to cache and to replay evaluations.
#[test]
fn a_frame_depends_only_on_its_start_state() {
    let mut a = sim(10, Fabric::default(), &[0]);
    lift_corner(&mut a, 5);
    let start = a.state().clone();
    let target = [Vec3::new(0.2, 0.4, 0.2)];
    a.advance_frame(DT, &target).unwrap();

    let mut b = sim(10, Fabric::default(), &[0]);
    lift_corner(&mut b, 9);
    b.set_state(&start);
    b.advance_frame(DT, &target).unwrap();
    assert_eq!(a.state(), b.state());
}

/// A step that fails its checks is split. Here the failure is a solve that stops at the
/// iteration cap: at the CG tolerance 1e-5 one of this lift's one-step frames does (at the
/// default 3e-4 every one converges and none is split).
#[test]
fn adaptive_substeps_agree_with_fine_fixed_steps() {
    let run = |substeps| {
        let grid = ClothGrid::new(10, 10, 1.0, 1.0);
        let params = SimParams {
            substeps,
            cg_tolerance: 1e-5,
            ..SimParams::default()
        };
        let mut s = Simulator::new(&grid, &Fabric::default(), &params, GRAVITY, &[0]);
        lift_corner(&mut s, 20);
        (s.state().positions.clone(), s.counters().steps)
    };
    let (fine, _) = run(Substeps::Fixed(32));
    let (adaptive, steps) = run(Substeps::Adaptive { max: 64 });
    let (coarse, _) = run(Substeps::Fixed(1));
    let err_adaptive = max_displacement(&fine, &adaptive);
    let err_coarse = max_displacement(&fine, &coarse);
    assert!(
        err_adaptive < err_coarse,
        "adaptive {err_adaptive} m, one step per frame {err_coarse} m"
    );
    assert!(
        steps > 20,
        "adaptive stepping never split a step ({steps} steps for 20 frames)"
    );
}

#[test]
fn excessive_strain_is_reported_as_divergence() {
    let grid = ClothGrid::new(6, 6, 1.0, 1.0);
    let params = SimParams {
        max_strain: 0.05,
        ..SimParams::default()
    };
    let fabric = Fabric {
        stretch: 10.0,
        ..Fabric::default()
    };
    let mut s = Simulator::new(&grid, &fabric, &params, GRAVITY, &[0]);
    // Yank the corner 2 m sideways in one frame: soft springs stretch far beyond 5 %.
    let err = s
        .advance_frame(DT, &[Vec3::new(-2.0, 0.5, 0.0)])
        .unwrap_err();
    assert!(
        matches!(
            err,
            SimError::Diverged {
                reason: Divergence::Strain { .. },
                ..
            }
        ),
        "got {err:?}"
    );
}

#[test]
fn bad_targets_are_rejected() {
    let mut s = sim(4, Fabric::default(), &[0]);
    assert_eq!(
        s.advance_frame(DT, &[]).unwrap_err(),
        SimError::TargetCount {
            expected: 1,
            got: 0
        }
    );
    assert_eq!(
        s.advance_frame(DT, &[Vec3::new(Real::NAN, 0.0, 0.0)])
            .unwrap_err(),
        SimError::NonFiniteTarget { index: 0 }
    );
}

/// The lift-corner clip is not chaotic at the default 4 substeps: moving the corner's path by
/// a millimetre moves the cloth by millimetres, not onto another branch of the swing. With
/// friction as a stick-or-slip projection after the solve, two of these three paths strayed by
/// 68 and 69 mm on average; with friction in the solve, 11.2, 0.9 and 0.7 mm.
#[test]
fn a_millimetre_of_corner_noise_moves_the_lift_corner_clip_by_millimetres() {
    use clothfit_cloth::model::Pose;
    use clothfit_cloth::pipeline::simulate_frames;
    use clothfit_cloth::synth::{lift_corner, LiftCornerParams};

    let synth = lift_corner(&LiftCornerParams::default()).expect("valid cameras");
    assert_eq!(synth.scene.sim.substeps, Substeps::Fixed(4));
    let run = |driven: &[Vec<Vec3>]| {
        simulate_frames(&synth.scene, &synth.fabric, &Pose::default(), driven)
            .expect("the preset is stable")
    };
    let reference = run(&synth.driven);
    let mut strays = Vec::new();
    for phase in [0.0, 1.0, 2.0] {
        // A deterministic wobble of 1 mm in the horizontal plane, from the lift on.
        let wobbled: Vec<Vec<Vec3>> = synth
            .driven
            .iter()
            .enumerate()
            .map(|(f, points)| {
                let a = 1.7 * f as Real + phase;
                let offset = if f > 8 {
                    Vec3::new(libm::sin(a), 0.0, libm::cos(a)) * 0.001
                } else {
                    Vec3::zeros()
                };
                points.iter().map(|p| p + offset).collect()
            })
            .collect();
        let frames = run(&wobbled);
        let total: Real = frames
            .iter()
            .zip(&reference)
            .flat_map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).norm()))
            .sum();
        strays.push(total / (frames.len() * frames[0].len()) as Real);
    }
    assert!(
        strays.iter().all(|&d| d < 0.02),
        "mean vertex distance to the unperturbed clip, m: {strays:?}"
    );
}
