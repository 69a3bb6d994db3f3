//! Numerical stability under stress: a grid over the corners of the fabric range, one step per
//! frame up to four, corners jerked by a metre in one frame, and drops from 2 m. Every case must
//! end finite with no particle more than 1 mm below the ground, or report a typed divergence.
//! `docs/stability.md` records the grid and its outcome counts (run with `--nocapture`).

use clothfit_cloth::dynamics::{ClothState, SimError, SimParams, Simulator, Substeps};
use clothfit_cloth::math::{Real, Vec3};
use clothfit_cloth::model::{ClothGrid, Fabric};
use proptest::prelude::*;

const DT: Real = 1.0 / 25.0;
const GROUND_TOLERANCE: Real = 1e-3;

#[derive(Clone, Copy, Debug)]
enum Scenario {
    /// The corner jerked 1 m in one frame, held, jerked back.
    Jerk,
    /// The cloth dropped flat from 2 m, tilted, with nothing held.
    Drop,
    /// The corner lifted 2 m, then dropped back to the ground in one frame.
    LiftAndDrop,
}

#[derive(Debug, PartialEq, Eq)]
enum Outcome {
    Stable,
    Diverged,
}

fn run(fabric: Fabric, substeps: u32, scenario: Scenario) -> Result<Outcome, String> {
    let grid = ClothGrid::new(10, 10, 1.0, 1.0);
    let params = SimParams {
        substeps: Substeps::Fixed(substeps),
        ..SimParams::default()
    };
    let driven = match scenario {
        Scenario::Drop => vec![],
        Scenario::Jerk | Scenario::LiftAndDrop => vec![0],
    };
    let mut sim = Simulator::new(&grid, &fabric, &params, Vec3::new(0.0, -9.81, 0.0), &driven);
    if let Scenario::Drop = scenario {
        let tilted: Vec<Vec3> = sim
            .state()
            .positions
            .iter()
            .map(|p| Vec3::new(p.x, 2.0 + 0.3 * p.x, p.z))
            .collect();
        sim.set_state(&ClothState::at_rest(tilted));
    }
    let targets = |f: usize| -> Vec<Vec3> {
        match scenario {
            Scenario::Drop => vec![],
            Scenario::Jerk => {
                let jerked = Vec3::new(0.6, 0.8, 0.0); // 1 m from the rest corner
                vec![if (3..15).contains(&f) {
                    jerked
                } else {
                    Vec3::zeros()
                }]
            }
            Scenario::LiftAndDrop => {
                vec![if f < 15 {
                    Vec3::new(0.0, 2.0 * (f as Real / 15.0), 0.0)
                } else {
                    Vec3::zeros()
                }]
            }
        }
    };
    for f in 1..=30 {
        match sim.advance_frame(DT, &targets(f)) {
            Ok(()) => {}
            Err(SimError::Diverged { reason, .. }) => {
                if std::env::var("STRESS_VERBOSE").is_ok() {
                    println!(
                        "{:?} stretch {:e} bend {:e} damping {} sub {substeps} frame {f}: {reason}",
                        scenario, fabric.stretch, fabric.bend, fabric.damping
                    );
                }
                return Ok(Outcome::Diverged);
            }
            Err(e) => return Err(format!("unexpected error {e}")),
        }
        let state = sim.state();
        for (i, p) in state.positions.iter().enumerate() {
            if !p.iter().all(|c| c.is_finite()) {
                return Err(format!(
                    "frame {f}: particle {i} not finite without a divergence report"
                ));
            }
            if p.y < -GROUND_TOLERANCE {
                return Err(format!(
                    "frame {f}: particle {i} is {} m below the ground",
                    -p.y
                ));
            }
        }
    }
    Ok(Outcome::Stable)
}

#[test]
fn stress_grid_is_stable_or_reports_divergence() {
    let mut failures = Vec::new();
    let (mut stable, mut diverged, mut total) = (0, 0, 0);
    for stretch in [1e1, 1e2, 1e3, 1e4, 1e5, 1e6] {
        for bend in [1e-6, 1e-3, 1.0] {
            for damping in [0.0, 1.0, 10.0] {
                for substeps in [1, 4] {
                    for scenario in [Scenario::Jerk, Scenario::Drop, Scenario::LiftAndDrop] {
                        let fabric = Fabric {
                            stretch,
                            shear: stretch / 10.0,
                            bend,
                            damping,
                            ..Fabric::default()
                        };
                        total += 1;
                        match run(fabric, substeps, scenario) {
                            Ok(Outcome::Stable) => stable += 1,
                            Ok(Outcome::Diverged) => diverged += 1,
                            Err(why) => failures.push(format!(
                                "stretch {stretch:e} bend {bend:e} damping {damping} substeps {substeps} {scenario:?}: {why}"
                            )),
                        }
                    }
                }
            }
        }
    }
    println!(
        "stress grid: {total} cases, {stable} stable, {diverged} reported divergence, {} failed",
        failures.len()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn random_fabrics_are_stable_or_report_divergence(
        log_stretch in 1.0..6.0f64,
        log_bend in -6.0..0.0f64,
        damping in 0.0..10.0f64,
        substeps in 1u32..5,
        scenario in prop_oneof![Just(Scenario::Jerk), Just(Scenario::Drop), Just(Scenario::LiftAndDrop)],
    ) {
        let stretch = libm::pow(10.0, log_stretch);
        let fabric = Fabric { stretch, shear: stretch / 10.0, bend: libm::pow(10.0, log_bend), damping, ..Fabric::default() };
        prop_assert!(run(fabric, substeps, scenario).is_ok());
    }
}
