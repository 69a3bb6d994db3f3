//! Attractors: a linear pull that lands the surface on its marker and does so more closely as
//! the stiffness grows, ray pulls that act across the ray only, forces that add up to what the
//! attractors exert, stability over many decades of stiffness, a force cap that keeps a wrong
//! targets from tearing the cloth, and a no-attractor path that is bit for bit what it was
//! before attractors existed.

use clothfit_cloth::dynamics::{
    AttractionLaw, Attractor, AttractorError, AttractorTarget, ClothState, SimError, SimParams,
    Simulator, SpringSet, Substeps,
};
use clothfit_cloth::math::{Real, Vec3};
use clothfit_cloth::model::{ClothGrid, Fabric};
use clothfit_cloth::tracks::AttractorSettings;

mod state_hash;
use state_hash::fingerprint;

const DT: Real = 1.0 / 25.0;
const GRAVITY: Vec3 = Vec3::new(0.0, -9.81, 0.0);

/// A lifted (or, with `jerk`, yanked) corner on an `n × n` cloth with air drag, so that
/// multigrid or Jacobi, contacts, friction, drag and (with `jerk`) Newton iterations all run.
/// `before_frame` runs before every frame.
fn reference_run(n: usize, jerk: bool, mut before_frame: impl FnMut(&mut Simulator)) -> Simulator {
    let grid = ClothGrid::new(n, n, 1.0, 1.0);
    let fabric = Fabric {
        drag: 0.5,
        ..Fabric::default()
    };
    let mut s = Simulator::new(&grid, &fabric, &SimParams::default(), GRAVITY, &[0]);
    for f in 1..=12 {
        let t = f as Real * DT;
        let target = if jerk && f > 6 {
            Vec3::new(0.6, 0.8, 0.0)
        } else {
            Vec3::new(0.2 * t, (1.5 * t).min(0.6), 0.1 * t)
        };
        before_frame(&mut s);
        s.advance_frame(DT, &[target])
            .expect("the reference run is stable");
    }
    s
}

/// Fingerprints of `reference_run` without attractors, for (grid side, jerk). They were
/// taken again when ground friction moved into the solve, those of the multigrid sides (12
/// and up) when its coarse levels took the friction, and all when the friction's tangential
/// speed became a square root instead of the C library's `hypot` and when the default CG
/// tolerance became 3e-4; until then they were those of the simulator before attractors were
/// added (commit 15b69ce).
const BEFORE_ATTRACTORS: [(usize, bool, u64); 3] = [
    (9, false, 0x85ae_24bf_8b2d_3150),
    (20, false, 0x5b5e_a745_b9be_b8eb),
    (12, true, 0x993f_9d2a_88d3_0e2f),
];

#[test]
fn no_attractors_give_bit_identical_results() {
    for (n, jerk, expected) in BEFORE_ATTRACTORS {
        let untouched = fingerprint(reference_run(n, jerk, |_| {}).state());
        assert_eq!(
            untouched, expected,
            "{n}×{n} (jerk {jerk}): {untouched:#x}, before attractors {expected:#x}"
        );
        let emptied = reference_run(n, jerk, |s| s.set_attractors(&[]).expect("none is valid"));
        assert_eq!(fingerprint(emptied.state()), expected, "{n}×{n}, set empty");
        // Attractors set and removed again leave nothing behind.
        let mut frame = 0;
        let cleared = reference_run(n, jerk, |s| {
            frame += 1;
            if frame == 1 {
                let far = AttractorTarget::Point(Vec3::new(5.0, 5.0, 5.0));
                let a = Attractor::new([1, 2, 3], [0.2, 0.3, 0.5], far, AttractionLaw::Linear, 1.0);
                s.set_attractors(&[a]).expect("valid");
            }
            s.clear_attractors();
        });
        assert_eq!(fingerprint(cleared.state()), expected, "{n}×{n}, cleared");
    }
}

/// The triangle of cell `(i, j)` that contains its centre's neighbourhood, and weights that
/// put the surface point inside it, away from its corners.
fn cell_attractor(
    grid: &ClothGrid,
    i: usize,
    j: usize,
    target: AttractorTarget,
    law: AttractionLaw,
    stiffness: Real,
) -> Attractor {
    let corner = |i, j| grid.index(i, j) as u32;
    Attractor::new(
        [corner(i, j), corner(i + 1, j + 1), corner(i + 1, j)],
        [0.3, 0.45, 0.25],
        target,
        law,
        stiffness,
    )
}

/// A cloth hung from the two corners of its first row, 1.2 m up.
fn hanging(n: usize, fabric: Fabric) -> Simulator {
    let grid = ClothGrid::new(n, n, 1.0, 1.0);
    let pins = [grid.index(0, 0), grid.index(n - 1, 0)];
    let mut s = Simulator::new(&grid, &fabric, &SimParams::default(), GRAVITY, &pins);
    let start: Vec<Vec3> = s
        .state()
        .positions
        .iter()
        .map(|p| Vec3::new(p.x, 1.2, p.z))
        .collect();
    s.set_state(&ClothState::at_rest(start));
    s
}

const HANGING_PINS: [Vec3; 2] = [Vec3::new(0.0, 1.2, 0.0), Vec3::new(1.0, 1.2, 0.0)];

#[test]
fn linear_marker_holds_a_hanging_cloth_closer_as_stiffness_grows() {
    let n = 12;
    let grid = ClothGrid::new(n, n, 1.0, 1.0);
    // Hanging freely, the free edge ends about 1 m below the pins; the marker holds a point
    // near it up and forward.
    let marker = Vec3::new(0.5, 0.5, 0.45);
    let fabric = Fabric {
        damping: 2.0,
        ..Fabric::default()
    };
    let mut errors = Vec::new();
    for k in [1.0, 10.0, 100.0, 1e3, 1e4] {
        let a = cell_attractor(
            &grid,
            5,
            n - 3,
            AttractorTarget::Point(marker),
            AttractionLaw::Linear,
            k,
        );
        let mut s = hanging(n, fabric);
        for _ in 0..100 {
            s.set_attractors(&[a]).expect("valid attractor");
            s.advance_frame(DT, &HANGING_PINS).expect("stable");
        }
        errors.push((k, a.distance(&s.state().positions)));
    }
    println!("stiffness N/m, distance to marker m: {errors:?}");
    for pair in errors.windows(2) {
        assert!(
            pair[1].1 < 0.5 * pair[0].1,
            "tenfold stiffness should at least halve the distance: {errors:?}"
        );
    }
    let (_, last) = errors[errors.len() - 1];
    assert!(
        last < 2e-3,
        "at 1e4 N/m the point is {last} m off its marker"
    );
    // Without the marker the point hangs far from it.
    let mut free = hanging(n, fabric);
    for _ in 0..100 {
        free.advance_frame(DT, &HANGING_PINS).expect("stable");
    }
    let a = cell_attractor(
        &grid,
        5,
        n - 3,
        AttractorTarget::Point(marker),
        AttractionLaw::Linear,
        1.0,
    );
    let unheld = a.distance(&free.state().positions);
    assert!(unheld > 0.3, "the unheld point is only {unheld} m off");
}

/// Particle masses of a fabric on a grid, as the simulator computes them.
fn masses(grid: &ClothGrid, fabric: &Fabric) -> Vec<Real> {
    grid.particle_areas()
        .iter()
        .map(|a| a * fabric.density)
        .collect()
}

fn momentum(mass: &[Real], state: &ClothState) -> Vec3 {
    state.velocities.iter().zip(mass).map(|(v, m)| v * *m).sum()
}

/// A cloth in weightless, still air: no gravity, no damping, no drag, 1 m above the ground.
fn floating(n: usize, params: &SimParams) -> (Simulator, Fabric) {
    let grid = ClothGrid::new(n, n, 1.0, 1.0);
    let fabric = Fabric {
        damping: 0.0,
        drag: 0.0,
        ..Fabric::default()
    };
    let mut s = Simulator::new(&grid, &fabric, params, Vec3::zeros(), &[]);
    let lifted: Vec<Vec3> = s
        .state()
        .positions
        .iter()
        .map(|p| p + Vec3::new(0.0, 1.0, 0.0))
        .collect();
    s.set_state(&ClothState::at_rest(lifted));
    (s, fabric)
}

#[test]
fn ray_attractor_pulls_onto_the_ray_and_leaves_motion_along_it_alone() {
    let n = 10;
    // A tight solve: the invariant below holds to the solver's tolerance.
    let params = SimParams {
        cg_tolerance: 1e-10,
        cg_max_iterations: 1000,
        ..SimParams::default()
    };
    let (mut s, fabric) = floating(n, &params);
    let grid = s.grid().clone();
    let mass = masses(&grid, &fabric);
    let total_mass: Real = mass.iter().sum();
    // The whole cloth drifts along the ray at 0.5 m/s.
    let along = Vec3::new(1.0, 0.3, 0.5).normalize();
    let mut state = s.state().clone();
    state.velocities.iter_mut().for_each(|v| *v = along * 0.5);
    s.set_state(&state);
    let probe = cell_attractor(
        &grid,
        4,
        4,
        AttractorTarget::Point(Vec3::zeros()),
        AttractionLaw::Linear,
        1.0,
    );
    let p = probe.surface_point(&s.state().positions);
    // A ray 8 cm off the surface point, its moment computed as p × d; its direction is not
    // unit, which Plücker coordinates allow.
    let off = along.cross(&Vec3::new(0.0, 1.0, 0.0)).normalize() * 0.08;
    let ray = AttractorTarget::ray_through(p + off, along * 2.5);
    let a = Attractor {
        target: ray,
        stiffness: 1e3,
        ..probe
    };
    let start = a.distance(&s.state().positions);
    let momentum_along = |s: &Simulator| momentum(&mass, s.state()).dot(&along);
    let expected = total_mass * 0.5;
    for frame in 1..=25 {
        s.set_attractors(&[a]).expect("valid attractor");
        s.advance_frame(DT, &[]).expect("stable");
        let drift = momentum_along(&s) / expected - 1.0;
        assert!(
            drift.abs() < 1e-8,
            "frame {frame}: momentum along the ray changed by {drift:e} (relative)"
        );
    }
    let end = a.distance(&s.state().positions);
    assert!(
        end < 0.05 * start,
        "distance to the ray went from {start} m to only {end} m"
    );
    // Only the pull across the ray changes the momentum, and the cloth kept drifting.
    let p_end = a.surface_point(&s.state().positions);
    let travelled = (p_end - p).dot(&along);
    assert!(
        (travelled - 0.5).abs() < 0.05,
        "the point drifted {travelled} m along the ray in 1 s at 0.5 m/s"
    );
}

/// With one step per frame and no other external force, backward Euler makes the momentum
/// gained equal `h Σ F` at the step's end: the attractors' forces spread to the corners lose
/// nothing, also where two attractors share particles.
#[test]
fn spread_forces_add_up_to_the_attractors_pull() {
    let params = SimParams {
        substeps: Substeps::Fixed(1),
        cg_tolerance: 1e-10,
        cg_max_iterations: 1000,
        ..SimParams::default()
    };
    let (mut s, fabric) = floating(8, &params);
    let grid = s.grid().clone();
    let mass = masses(&grid, &fabric);
    let x0 = s.state().positions.clone();
    let first = cell_attractor(
        &grid,
        2,
        3,
        AttractorTarget::Point(Vec3::new(0.4, 1.3, 0.2)),
        AttractionLaw::Linear,
        0.1,
    );
    // Shares the corner (3, 4) with the first.
    let corner = |i, j| grid.index(i, j) as u32;
    let second = Attractor::new(
        [corner(3, 4), corner(3, 5), corner(4, 5)],
        [0.6, 0.1, 0.3],
        AttractorTarget::ray_through(Vec3::new(0.5, 1.0, 0.9), Vec3::new(0.0, 0.4, 1.0)),
        AttractionLaw::Linear,
        0.2,
    );
    assert!(first.distance(&x0) > 0.2 && second.distance(&x0) > 0.1);
    s.set_attractors(&[first, second])
        .expect("valid attractors");
    s.advance_frame(DT, &[]).expect("stable");
    let x1 = &s.state().positions;
    let impulse = (first.force(x1) + second.force(x1)) * DT;
    let gained = momentum(&mass, s.state());
    let err = (gained - impulse).norm() / impulse.norm();
    assert!(
        err < 1e-6,
        "momentum {gained} vs impulse {impulse}: relative error {err:e}"
    );
}

/// Where the stiffness sweeps put their four attractors.
#[derive(Clone, Copy, Debug)]
enum Sweep {
    /// A 20×20 cloth lying on the ground, pulled toward markers 3 cm above it.
    LiftOffGround,
    /// A 20×20 cloth falling from two pinned corners, held by markers 3 cm above where it
    /// starts.
    HoldByMarkers,
    /// As `HoldByMarkers`, with camera rays slanted down through the markers: the held points
    /// may slide down their rays. (On the ground, a slanted ray would press the point into it,
    /// and the step's friction, capped by a normal impulse that grows with the stiffness, would
    /// hold it a millimetre or so off the ray.)
    HoldByRays,
}

/// Runs one second of `sweep` with stiffness `k`; returns the largest distance from an
/// attractor's point to its target at the end.
fn stiffness_sweep_case(law: AttractionLaw, sweep: Sweep, k: Real) -> Result<Real, String> {
    let n = 20;
    let grid = ClothGrid::new(n, n, 1.0, 1.0);
    let (mut s, pins): (Simulator, &[Vec3]) = match sweep {
        Sweep::LiftOffGround => (
            Simulator::new(
                &grid,
                &Fabric::default(),
                &SimParams::default(),
                GRAVITY,
                &[],
            ),
            &[],
        ),
        Sweep::HoldByMarkers | Sweep::HoldByRays => (hanging(n, Fabric::default()), &HANGING_PINS),
    };
    let x0 = s.state().positions.clone();
    let attractors: Vec<Attractor> = [(3, 4), (15, 5), (9, 10), (5, 15)]
        .iter()
        .map(|&(i, j)| {
            let probe = cell_attractor(&grid, i, j, AttractorTarget::Point(Vec3::zeros()), law, k);
            let above = probe.surface_point(&x0) + Vec3::new(0.0, 0.03, 0.0);
            let target = match sweep {
                Sweep::HoldByRays => AttractorTarget::ray_through(above, Vec3::new(0.3, -1.0, 0.2)),
                _ => AttractorTarget::Point(above),
            };
            Attractor { target, ..probe }
        })
        .collect();
    for frame in 1..=25 {
        s.set_attractors(&attractors)
            .map_err(|e| format!("rejected: {e}"))?;
        s.advance_frame(DT, pins)
            .map_err(|e| format!("frame {frame}: {e}"))?;
    }
    let x = &s.state().positions;
    if !x.iter().all(|p| p.iter().all(|c| c.is_finite())) {
        return Err("non-finite positions".into());
    }
    Ok(attractors
        .iter()
        .map(|a| a.distance(x))
        .fold(0.0, Real::max))
}

const SWEEPS: [Sweep; 3] = [
    Sweep::LiftOffGround,
    Sweep::HoldByMarkers,
    Sweep::HoldByRays,
];

/// Sweeps `law` over stiffnesses `10^e` for `e` in `exponents`: every run must stay stable, and
/// the stiffest must hold its points within `tolerance` of their targets.
fn sweep_stiffness(law: AttractionLaw, exponents: std::ops::RangeInclusive<i32>, tolerance: Real) {
    for sweep in SWEEPS {
        let mut errors = Vec::new();
        for e in exponents.clone() {
            let k = (10.0 as Real).powi(e);
            match stiffness_sweep_case(law, sweep, k) {
                Ok(err) => errors.push((k, err)),
                Err(why) => panic!("{law:?}, {sweep:?}, k = {k:e}: {why}"),
            }
        }
        println!("{law:?} {sweep:?}: (stiffness, worst distance m) {errors:?}");
        let (_, stiffest) = errors[errors.len() - 1];
        assert!(
            stiffest < tolerance,
            "{law:?}, {sweep:?}: the stiffest pull leaves a point {stiffest} m off"
        );
    }
}

#[test]
fn linear_attractors_are_stable_over_eight_decades_of_stiffness() {
    sweep_stiffness(AttractionLaw::Linear, -2..=6, 1e-5);
}

/// Forty strong attractors on a cloth lying flat, each toward its own wrong target up to
/// 30 cm off in a random direction (mismatched tracks), for one second: the largest strain
/// over the run, or why it stopped.
fn wrong_targets_strain(law: AttractionLaw, k: Real, max_force: Real) -> Result<Real, String> {
    let n = 20;
    let grid = ClothGrid::new(n, n, 1.0, 1.0);
    let mut s = Simulator::new(
        &grid,
        &Fabric::default(),
        &SimParams::default(),
        GRAVITY,
        &[],
    );
    // A fixed linear congruential sequence in [0, 1): the same "random" targets every run.
    let mut seed: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = move || {
        seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (seed >> 11) as Real / (1u64 << 53) as Real
    };
    let x0 = s.state().positions.clone();
    let attractors: Vec<Attractor> = (0..40)
        .map(|_| {
            let (i, j) = ((next() * 18.0) as usize, (next() * 18.0) as usize);
            let probe = cell_attractor(&grid, i, j, AttractorTarget::Point(Vec3::zeros()), law, k);
            let off = Vec3::new(next() - 0.5, next() * 0.5, next() - 0.5) * 0.6;
            let target = AttractorTarget::Point(probe.surface_point(&x0) + off);
            Attractor { target, ..probe }.with_max_force(max_force)
        })
        .collect();
    let springs = SpringSet::new(&grid, &Fabric::default());
    let mut worst: Real = 0.0;
    for frame in 1..=25 {
        s.set_attractors(&attractors)
            .map_err(|e| format!("rejected: {e}"))?;
        s.advance_frame(DT, &[])
            .map_err(|e| format!("frame {frame}: {e}"))?;
        worst = worst.max(springs.max_structural_strain(&s.state().positions));
    }
    Ok(worst)
}

/// Uncapped, strong pulls toward mismatched targets tear the cloth (its strain passes the
/// simulator's limit, 4) in the first substeps; capped at the default 1 N each, the same
/// pulls crumple it (about 50 % strain) and stay stable, and so do caps up to 100 N.
#[test]
fn a_force_cap_keeps_wrong_targets_from_tearing_the_cloth() {
    for (law, k) in [
        (AttractionLaw::Linear, 1e4),
        (AttractionLaw::Reciprocal, 1e2),
        (AttractionLaw::InverseSquare, 1e1),
    ] {
        let uncapped = wrong_targets_strain(law, k, Real::INFINITY);
        assert!(
            matches!(&uncapped, Err(why) if why.contains("strained")),
            "{law:?}: uncapped {uncapped:?}"
        );
        for cap in [AttractorSettings::DEFAULT_MAX_FORCE, 100.0] {
            let strain = wrong_targets_strain(law, k, cap)
                .unwrap_or_else(|why| panic!("{law:?}, cap {cap} N: {why}"));
            assert!(strain < 2.0, "{law:?}, cap {cap} N: strain {strain}");
        }
    }
}

/// The reciprocal laws' secant stiffness at the target is `k/ε²` and `k/ε³`; these ranges take
/// it from a gentle pull to 1e6 N/m, where an explicit force would blow up.
#[test]
fn reciprocal_attractors_are_stable_from_weak_to_stiff() {
    sweep_stiffness(AttractionLaw::Reciprocal, -6..=2, 1e-5);
    sweep_stiffness(AttractionLaw::InverseSquare, -8..=0, 1e-5);
}

/// At `d = 0` the reciprocal laws' pull vanishes and their secant stiffness peaks (`k/ε²`,
/// `k/ε³`), here with a tiny softening: nothing may become infinite or NaN.
#[test]
fn reciprocal_laws_stay_finite_with_the_target_on_the_surface() {
    for law in [AttractionLaw::Reciprocal, AttractionLaw::InverseSquare] {
        for ray in [false, true] {
            let (mut s, _) = floating(10, &SimParams::default());
            let grid = s.grid().clone();
            let x0 = s.state().positions.clone();
            let mut a =
                cell_attractor(&grid, 4, 4, AttractorTarget::Point(Vec3::zeros()), law, 1.0)
                    .with_softening(1e-4);
            let p = a.surface_point(&x0);
            a.target = if ray {
                AttractorTarget::ray_through(p, Vec3::new(0.2, 1.0, 0.1))
            } else {
                AttractorTarget::Point(p)
            };
            s.set_attractors(&[a]).expect("valid");
            for _ in 0..10 {
                s.advance_frame(DT, &[]).expect("stable");
            }
            let x = &s.state().positions;
            assert!(s.energy().is_finite(), "{law:?}, ray {ray}: energy");
            if ray {
                // The foot of the ray is off by rounding, which the peak stiffness turns into a
                // force of about κ·1e-16 m: the cloth may drift, but stays on the ray.
                let d = a.distance(x);
                assert!(d < 1e-9, "{law:?}, ray: {d} m off the ray");
            } else {
                // The offset is exactly zero and so is the force; only the rounding in the
                // rest state's bending stencils moves anything.
                let moved = x
                    .iter()
                    .zip(&x0)
                    .map(|(p, q)| (p - q).norm())
                    .fold(0.0, Real::max);
                assert!(
                    moved < 1e-12,
                    "{law:?}: the cloth moved {moved} m under zero pull"
                );
            }
        }
    }
}

#[test]
fn energy_counts_the_attractor_potential() {
    let (mut s, _) = floating(6, &SimParams::default());
    let grid = s.grid().clone();
    let before = s.energy();
    let mut a = cell_attractor(
        &grid,
        1,
        1,
        AttractorTarget::Point(Vec3::zeros()),
        AttractionLaw::Linear,
        4.0,
    );
    let p = a.surface_point(&s.state().positions);
    a.target = AttractorTarget::Point(p + Vec3::new(0.0, 0.0, 0.5));
    s.set_attractors(&[a]).expect("valid");
    let added = s.energy() - before;
    assert!((added - 0.5 * 4.0 * 0.25).abs() < 1e-12, "added {added} J");
}

#[test]
fn invalid_attractors_are_rejected_and_the_old_ones_kept() {
    let (mut s, _) = floating(4, &SimParams::default());
    let good = Attractor::new(
        [0, 1, 5],
        [0.2, 0.3, 0.5],
        AttractorTarget::Point(Vec3::new(0.0, 2.0, 0.0)),
        AttractionLaw::Linear,
        1.0,
    );
    s.set_attractors(&[good]).expect("valid");
    let bad = Attractor {
        triangle: [0, 1, 16],
        ..good
    };
    assert_eq!(
        s.set_attractors(&[good, bad]).unwrap_err(),
        SimError::InvalidAttractor {
            index: 1,
            reason: AttractorError::ParticleOutOfRange {
                particle: 16,
                particles: 16
            }
        }
    );
    assert_eq!(s.attractors(), &[good]);
}
