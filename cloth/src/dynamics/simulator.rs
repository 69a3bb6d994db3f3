use crate::math::{Real, Vec3};
use crate::model::{ClothGrid, Fabric};

use super::attractor::Attractor;
use super::error::{Divergence, SimError};
use super::multigrid::Multigrid;
use super::params::{SimParams, Substeps};
use super::self_collision::SelfCollider;
use super::springs::SpringSet;
use super::state::ClothState;
use super::surface_hit::SurfaceHit;
use super::system::{AttractionTerm, CgScratch, Constraint, ImplicitSystem};

/// Particles faster than this are taken as a sign of runaway energy, m/s.
const MAX_SPEED: Real = 1.0e3;
/// A particle at or below this height rests on the ground, m.
const CONTACT_HEIGHT: Real = 1.0e-9;
/// Adaptive stepping halves a step whose largest strain grows by more than this.
const ADAPTIVE_STRAIN_GROWTH: Real = 0.05;
/// Newton iterations after the linearised step, at most.
const MAX_NEWTON_ITERATIONS: usize = 16;
/// Newton iterations start only when a step stretches its most strained spring by more than
/// this: the signature of a linearisation that failed. Other steps take none.
const NEWTON_STRAIN_GROWTH: Real = 0.02;
/// The linearised step is accepted once the backward-Euler residual at its end is this small
/// relative to the step's right-hand side.
const NEWTON_TOLERANCE: Real = 1e-2;
/// Solves per step that may release contacts turned adhesive and solve again.
const MAX_CONTACT_PASSES: usize = 3;
/// A resting particle is released mid-step when the ground would pull it down by more than
/// this fraction of its weight; weaker pulls are released by the next step's force test.
const ADHESION_RELEASE: Real = 0.1;
/// Below this tangential speed, m/s, ground friction acts as a viscous drag that brings the
/// particle to rest rather than as a constant force (regularised Coulomb friction). From 1 to
/// 50 mm/s it changes little (`clothfit bench sensitivity`); a cloth held below its sliding
/// load creeps at less than this.
const STICK_SPEED: Real = 0.005;

/// What a linear solve computes.
#[derive(Clone, Copy)]
enum Unknown {
    /// The step's velocity change Δv (Baraff & Witkin).
    VelocityChange,
    /// A Newton correction added to Δv.
    Correction,
}

/// Counters of the work done, for benchmarks and tuning.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SimCounters {
    /// Implicit-Euler steps taken (including retried ones).
    pub steps: u64,
    /// Linear solves (more than one per step when contacts are released).
    pub solves: u64,
    /// Conjugate-gradient iterations over all solves.
    pub cg_iterations: u64,
    /// Solves that stopped at the iteration cap.
    pub unconverged: u64,
    /// Newton iterations beyond the linearised step.
    pub newton_iterations: u64,
    /// Particle–triangle pairs examined by self-collision (zero when it is off).
    pub self_collision_pairs: u64,
    /// Self-collision repulsion impulses applied.
    pub self_collision_impulses: u64,
    /// Steps whose self-collision contacts were still violated after the last sweep.
    pub self_collision_unresolved: u64,
}

/// A mass-spring cloth integrated with implicit Euler (Baraff & Witkin 1998): one linearised
/// Newton step per substep, solved by conjugate gradients in which driven points and ground
/// contacts are exact constraints (filtered CG), preconditioned by a geometric-multigrid V-cycle
/// on grids of 12×12 and more and by Jacobi below. [`Attractor`]s, set per frame with
/// [`set_attractors`](Simulator::set_attractors), pull points of the surface toward markers or
/// camera rays; with none set, none of their code runs. With
/// [`SimParams::self_collision`] set, each step ends with cloth–cloth repulsion and friction
/// (Bridson, Fedkiw and Anderson 2002); without it, none of that code runs either.
///
/// ```
/// use clothfit_cloth::dynamics::{SimParams, Simulator};
/// use clothfit_cloth::math::Vec3;
/// use clothfit_cloth::model::{ClothGrid, Fabric};
///
/// let grid = ClothGrid::new(10, 10, 1.0, 1.0);
/// let driven = [grid.index(0, 0)];
/// let mut sim = Simulator::new(&grid, &Fabric::default(), &SimParams::default(),
///                              Vec3::new(0.0, -9.81, 0.0), &driven);
/// // Lift the corner 20 cm in one frame at 25 fps.
/// sim.advance_frame(0.04, &[Vec3::new(0.0, 0.2, 0.0)]).unwrap();
/// assert!((sim.state().positions[0].y - 0.2).abs() < 1e-12);
/// ```
#[derive(Clone, Debug)]
pub struct Simulator {
    params: SimParams,
    fabric: Fabric,
    gravity: Vec3,
    grid: ClothGrid,
    springs: SpringSet,
    mass: Vec<Real>,
    area: Vec<Real>,
    driven: Vec<usize>,
    /// Pulls on the surface for the coming frames; empty unless tracks are in use.
    attractors: Vec<Attractor>,
    /// Cloth–cloth contact, when the parameters ask for it.
    collider: Option<SelfCollider>,
    state: ClothState,
    counters: SimCounters,
    scratch: Scratch,
}

#[derive(Clone, Debug, Default)]
struct Scratch {
    system: ImplicitSystem,
    /// The coarse levels that precondition `system`.
    multigrid: Multigrid,
    cg: CgScratch,
    force: Vec<Vec3>,
    rhs: Vec<Vec3>,
    dv: Vec<Vec3>,
    a_dv: Vec<Vec3>,
    /// A Newton correction to `dv`.
    delta: Vec<Vec3>,
    /// The Newton iterate's positions and velocities.
    xk: Vec<Vec3>,
    vk: Vec<Vec3>,
    normals: Vec<Vec3>,
    /// Per particle, the ground's friction coefficient for this step, force per tangential
    /// speed (kg/s); empty when no particle rests on a surface with friction.
    ground_friction: Vec<Real>,
    /// States to come back to when an adaptive step is split, one per depth.
    snapshots: Vec<ClothState>,
}

impl Simulator {
    /// A simulator for `grid` made of `fabric`, starting flat and at rest in the default pose,
    /// with the particles at indices `driven` following prescribed targets.
    pub fn new(
        grid: &ClothGrid,
        fabric: &Fabric,
        params: &SimParams,
        gravity: Vec3,
        driven: &[usize],
    ) -> Simulator {
        let area = grid.particle_areas();
        let mass: Vec<Real> = area.iter().map(|a| a * fabric.density).collect();
        let state = ClothState::at_rest(grid.flat_positions(&Default::default()));
        let springs = SpringSet::new(grid, fabric);
        let collider = params
            .self_collision
            .map(|p| SelfCollider::new(grid, &mass, &p));
        let scratch = Scratch {
            multigrid: Multigrid::new(grid, fabric),
            ..Scratch::default()
        };
        Simulator {
            params: *params,
            fabric: *fabric,
            gravity,
            grid: grid.clone(),
            springs,
            mass,
            area,
            driven: driven.to_vec(),
            attractors: Vec::new(),
            collider,
            state,
            counters: SimCounters::default(),
            scratch,
        }
    }

    /// The current state.
    pub fn state(&self) -> &ClothState {
        &self.state
    }

    /// Continues from `state` (which must belong to this grid).
    pub fn set_state(&mut self, state: &ClothState) {
        assert_eq!(
            state.positions.len(),
            self.grid.len(),
            "state of another grid"
        );
        self.state.copy_from(state);
    }

    /// The grid being simulated.
    pub fn grid(&self) -> &ClothGrid {
        &self.grid
    }

    /// Each particle's mass, kg.
    pub fn masses(&self) -> &[Real] {
        &self.mass
    }

    /// The fabric being simulated.
    pub fn fabric(&self) -> &Fabric {
        &self.fabric
    }

    /// The driven particles' indices, in target order.
    pub fn driven(&self) -> &[usize] {
        &self.driven
    }

    /// Pulls the cloth toward `attractors` from now on, replacing the ones set before (an empty
    /// slice removes them). Targets move from frame to frame, so trackers call this before
    /// each [`advance_frame`](Simulator::advance_frame). On error the previous attractors stay.
    pub fn set_attractors(&mut self, attractors: &[Attractor]) -> Result<(), SimError> {
        let particles = self.grid.len();
        for (index, a) in attractors.iter().enumerate() {
            a.validate(particles)
                .map_err(|reason| SimError::InvalidAttractor { index, reason })?;
        }
        self.attractors.clear();
        self.attractors.extend_from_slice(attractors);
        Ok(())
    }

    /// Removes every attractor.
    pub fn clear_attractors(&mut self) {
        self.attractors.clear();
    }

    /// The attractors in effect.
    pub fn attractors(&self) -> &[Attractor] {
        &self.attractors
    }

    /// Where the ray from `origin` along `direction` first meets the cloth at its current
    /// positions, or `None` if it misses (or `direction` is zero or not finite). Attach an
    /// attractor there with [`SurfaceHit::attractor`], for points tracked without texture
    /// coordinates.
    pub fn cast_ray(&self, origin: &Vec3, direction: &Vec3) -> Option<SurfaceHit> {
        self.cast_rays(&[(*origin, *direction)]).pop().flatten()
    }

    /// [`cast_ray`](Simulator::cast_ray) for many rays `(origin, direction)`, sharing one
    /// bounding-volume tree.
    pub fn cast_rays(&self, rays: &[(Vec3, Vec3)]) -> Vec<Option<SurfaceHit>> {
        SurfaceHit::cast_all(&self.grid.triangles(), &self.state.positions, rays)
    }

    /// Work counters since construction.
    pub fn counters(&self) -> SimCounters {
        self.counters
    }

    /// Kinetic plus elastic plus gravitational energy, J, plus the attractors' potential.
    pub fn energy(&self) -> Real {
        let x = &self.state.positions;
        let kinetic: Real = self
            .state
            .velocities
            .iter()
            .zip(&self.mass)
            .map(|(v, m)| 0.5 * m * v.norm_squared())
            .sum();
        let gravity: Real = x
            .iter()
            .zip(&self.mass)
            .map(|(p, m)| -m * self.gravity.dot(p))
            .sum();
        let attraction: Real = self.attractors.iter().map(|a| a.energy(x)).sum();
        kinetic + gravity + self.springs.energy(x) + attraction
    }

    /// Advances one video frame of `frame_dt` seconds. Driven points move linearly from where
    /// they are to `targets` (one per driven particle, in order) over the frame.
    pub fn advance_frame(&mut self, frame_dt: Real, targets: &[Vec3]) -> Result<(), SimError> {
        if targets.len() != self.driven.len() {
            return Err(SimError::TargetCount {
                expected: self.driven.len(),
                got: targets.len(),
            });
        }
        if let Some(index) = targets
            .iter()
            .position(|t| !t.iter().all(|v| v.is_finite()))
        {
            return Err(SimError::NonFiniteTarget { index });
        }
        let start: Vec<Vec3> = self
            .driven
            .iter()
            .map(|&i| self.state.positions[i])
            .collect();
        let path = DrivenPath {
            start: &start,
            end: targets,
        };
        match self.params.substeps {
            Substeps::Fixed(n) => {
                let n = n.max(1);
                for k in 0..n {
                    let (s0, s1) = (k as Real / n as Real, (k + 1) as Real / n as Real);
                    self.step(frame_dt * (s1 - s0), &path, s1)?;
                }
                Ok(())
            }
            Substeps::Adaptive { max } => {
                let depth = max.max(1).ilog2();
                self.advance_adaptive(frame_dt, &path, 0.0, 1.0, depth)
            }
        }
    }

    /// Integrates the part `[s0, s1]` of a frame in one step, or, when that step fails its
    /// checks and `depth` allows, in two halves.
    fn advance_adaptive(
        &mut self,
        frame_dt: Real,
        path: &DrivenPath,
        s0: Real,
        s1: Real,
        depth: u32,
    ) -> Result<(), SimError> {
        if depth == 0 {
            return self.step(frame_dt * (s1 - s0), path, s1).map(|_| ());
        }
        let level = depth as usize;
        if self.scratch.snapshots.len() <= level {
            self.scratch.snapshots.resize(level + 1, self.state.clone());
        }
        self.scratch.snapshots[level].copy_from(&self.state);
        let strain_before = self.springs.max_structural_strain(&self.state.positions);
        let accepted = match self.step(frame_dt * (s1 - s0), path, s1) {
            Ok(converged) => {
                let strain = self.springs.max_structural_strain(&self.state.positions);
                converged && strain - strain_before <= ADAPTIVE_STRAIN_GROWTH
            }
            Err(_) => false,
        };
        if accepted {
            return Ok(());
        }
        self.state.copy_from(&self.scratch.snapshots[level]);
        let mid = 0.5 * (s0 + s1);
        self.advance_adaptive(frame_dt, path, s0, mid, depth - 1)?;
        self.advance_adaptive(frame_dt, path, mid, s1, depth - 1)
    }

    /// One implicit-Euler step of `h` seconds that brings the driven points to `path.at(s_end)`.
    /// Returns whether every linear solve converged.
    fn step(&mut self, h: Real, path: &DrivenPath, s_end: Real) -> Result<bool, SimError> {
        self.counters.steps += 1;
        // Baraff & Witkin: one Newton step of backward Euler, linearised at the start.
        self.begin_iterate();
        self.linearise(h);
        self.baraff_witkin_rhs(h);
        self.constrain(h, path, s_end);
        if self.friction_coefficients(h) {
            self.add_friction(h);
            self.rhs_from_force(h);
        }
        let mut converged = self.solve(Unknown::VelocityChange);
        for _ in 1..MAX_CONTACT_PASSES {
            if !self.release_adhesive_contacts(h) {
                break;
            }
            converged = self.solve(Unknown::VelocityChange);
        }
        // A step that rotates springs far (a jerked corner, a hard landing) defeats the
        // linearisation and leaves them stretched; full Newton iterations on the backward-Euler
        // equations, linearised where the step ended, pull them back.
        let reference = self.residual_norm();
        self.advance_iterate(h);
        let strain_growth = self.springs.max_structural_strain(&self.scratch.xk)
            - self.springs.max_structural_strain(&self.state.positions);
        let iterations = if strain_growth > NEWTON_STRAIN_GROWTH {
            MAX_NEWTON_ITERATIONS
        } else {
            0
        };
        for k in 0..iterations {
            if k > 0 {
                self.advance_iterate(h);
            }
            self.linearise(h);
            self.add_friction(h);
            self.newton_rhs(h);
            if self.residual_norm() <= NEWTON_TOLERANCE * reference {
                break;
            }
            self.counters.newton_iterations += 1;
            converged &= self.solve(Unknown::Correction);
            // Contacts the corrected step pulls off the ground are free in the next iteration.
            self.release_adhesive_contacts(h);
        }
        if self.collider.is_some() {
            self.collide_self(h);
        }
        self.integrate(h);
        self.check()?;
        Ok(converged)
    }

    /// Starts the Newton iterate at the step's start state.
    fn begin_iterate(&mut self) {
        let Scratch { xk, vk, .. } = &mut self.scratch;
        xk.clone_from(&self.state.positions);
        vk.clone_from(&self.state.velocities);
    }

    /// Moves the iterate to `v = v₀ + Δv`, `x = x₀ + h v`.
    fn advance_iterate(&mut self, h: Real) {
        let Scratch { xk, vk, dv, .. } = &mut self.scratch;
        for ((((x, v), x0), v0), d) in xk
            .iter_mut()
            .zip(vk.iter_mut())
            .zip(&self.state.positions)
            .zip(&self.state.velocities)
            .zip(dv.iter())
        {
            *v = v0 + d;
            *x = x0 + *v * h;
        }
    }

    /// Forces at the iterate and the system linearised around it.
    fn linearise(&mut self, h: Real) {
        let n = self.grid.len();
        let Scratch {
            system,
            multigrid,
            force,
            normals,
            xk,
            vk,
            ..
        } = &mut self.scratch;
        let (x, v) = (&*xk, &*vk);
        let damping = self.fabric.damping;
        force.clear();
        force.extend(
            self.mass
                .iter()
                .zip(v)
                .map(|(&m, vi)| (self.gravity - vi * damping) * m),
        );
        system.linearise(&self.springs, &self.mass, x, h, damping);
        if self.fabric.drag > 0.0 {
            compute_normals(&self.grid, x, normals);
            for i in 0..n {
                let c = self.fabric.drag * self.area[i];
                let nrm = normals[i];
                force[i] -= nrm * (c * nrm.dot(&v[i]));
                system.drag.push((h * c, nrm));
            }
        }
        for ((&[a, b], &l0), &k) in self
            .springs
            .pairs
            .iter()
            .zip(&self.springs.rest)
            .zip(&self.springs.stiffness)
        {
            let (a, b) = (a as usize, b as usize);
            let delta = x[a] - x[b];
            let l = delta.norm();
            let d = if l > 0.0 { delta / l } else { Vec3::zeros() };
            let f = d * (k * (l - l0));
            force[a] -= f;
            force[b] += f;
        }
        for (&[a, b, c], &k) in self.springs.bends.iter().zip(&self.springs.bend_stiffness) {
            let (a, b, c) = (a as usize, b as usize, c as usize);
            let lap = (x[a] + x[c] - x[b] * 2.0) * k;
            force[a] -= lap;
            force[c] -= lap;
            force[b] += lap * 2.0;
        }
        let h2 = h * h;
        for a in &self.attractors {
            let (f, k) = a.linearise(a.surface_point(x));
            for (&i, &w) in a.triangle.iter().zip(&a.weights) {
                force[i as usize] += f * w;
            }
            system.attraction.push(AttractionTerm {
                corners: a.triangle,
                weights: a.weights,
                block: k.map(|v| v * h2),
            });
        }
        system.build_preconditioner(&self.springs);
        multigrid.linearise(x, h, damping, &system.attraction);
    }

    /// Regularised Coulomb friction on resting particles: a force `−c v_t` on the tangential
    /// velocity at the step's end, with `c = μ N / max(|v_t|, stick speed)` taken from the
    /// step's start speed and the ground's normal impulse as the right-hand side predicts it.
    /// A sliding particle feels μ N; a slow one is brought to rest smoothly. Unlike a
    /// stick-or-slip decision after the solve, this is continuous in the state, so the resting
    /// cloth does not branch on tiny differences. Returns whether any particle has friction.
    fn friction_coefficients(&mut self, h: Real) -> bool {
        let mu = self.fabric.friction;
        let Scratch {
            system,
            dv,
            rhs,
            ground_friction,
            ..
        } = &mut self.scratch;
        ground_friction.clear();
        if mu <= 0.0 {
            return false;
        }
        ground_friction.extend((0..dv.len()).map(|i| {
            if system.constraint[i] != Constraint::Ground {
                return 0.0;
            }
            // The impulse that stops the particle's fall and holds it against its load.
            let impulse = (system.diag[i] * dv[i].y - rhs[i].y).max(0.0);
            let v = self.state.velocities[i];
            mu * impulse / (h * tangential_speed(v).max(STICK_SPEED))
        }));
        true
    }

    /// Adds the ground friction of `friction_coefficients` to the forces at the iterate and
    /// to the system.
    fn add_friction(&mut self, h: Real) {
        let Scratch {
            system,
            multigrid,
            force,
            vk,
            ground_friction,
            ..
        } = &mut self.scratch;
        if ground_friction.is_empty() {
            return;
        }
        system.set_friction(ground_friction.iter().map(|c| h * c));
        multigrid.set_friction(&system.friction);
        for ((f, v), &c) in force.iter_mut().zip(vk.iter()).zip(ground_friction.iter()) {
            f.x -= c * v.x;
            f.z -= c * v.z;
        }
    }

    /// Marks driven, resting and landing particles as constrained and sets their prescribed
    /// Δv. A resting particle whose net impulse already points up is left free: it is being
    /// lifted.
    fn constrain(&mut self, h: Real, path: &DrivenPath, s_end: Real) {
        let Scratch {
            system, dv, rhs, ..
        } = &mut self.scratch;
        let ClothState {
            positions: x,
            velocities: v,
            acceleration,
            ..
        } = &self.state;
        system.constraint.clear();
        dv.clear();
        for (((xi, vi), ai), bi) in x.iter().zip(v).zip(acceleration).zip(rhs.iter()) {
            let guess = ai * h;
            let resting = xi.y <= CONTACT_HEIGHT && bi.y <= 0.0;
            // A particle that would pass through the ground this step lands in the solve, so
            // that its impact and friction act within the step instead of after it.
            let landing = xi.y > CONTACT_HEIGHT && xi.y + h * (vi.y + guess.y) < 0.0;
            if resting || landing {
                system.constraint.push(Constraint::Ground);
                // Land exactly on y = 0 at the step's end.
                dv.push(Vec3::new(guess.x, -xi.y / h - vi.y, guess.z));
            } else {
                system.constraint.push(Constraint::Free);
                dv.push(guess);
            }
        }
        for (k, &i) in self.driven.iter().enumerate() {
            system.constraint[i] = Constraint::Fixed;
            dv[i] = (path.at(k, s_end) - x[i]) / h - v[i];
        }
    }

    /// `b = h (f₀ − h K v₀)`: the right-hand side of the step linearised at its start.
    fn baraff_witkin_rhs(&mut self, h: Real) {
        let Scratch {
            system,
            force,
            a_dv,
            ..
        } = &mut self.scratch;
        a_dv.clear();
        a_dv.resize(force.len(), Vec3::zeros());
        // apply_stiffness adds h² K v₀.
        system.apply_stiffness(&self.state.velocities, a_dv);
        self.rhs_from_force(h);
    }

    /// `b = h f₀ − h² K v₀` from the forces, with `h² K v₀` left in `a_dv` by
    /// `baraff_witkin_rhs`.
    fn rhs_from_force(&mut self, h: Real) {
        let Scratch {
            force, rhs, a_dv, ..
        } = &mut self.scratch;
        rhs.clear();
        rhs.extend(force.iter().zip(a_dv.iter()).map(|(f, kv)| f * h - kv));
    }

    /// Releases resting particles that the ground pulls down (by more than the slack
    /// `ADHESION_RELEASE`); returns whether any was released.
    fn release_adhesive_contacts(&mut self, h: Real) -> bool {
        let Scratch { system, a_dv, .. } = &mut self.scratch;
        let weight = self.gravity.norm() * h;
        let mut released = false;
        for ((c, impulse), m) in system
            .constraint
            .iter_mut()
            .zip(a_dv.iter())
            .zip(&self.mass)
        {
            if *c == Constraint::Ground && impulse.y < -ADHESION_RELEASE * m * weight {
                *c = Constraint::Free;
                released = true;
            }
        }
        released
    }

    /// Norm of the free part of the right-hand side.
    fn residual_norm(&self) -> Real {
        let Scratch { system, rhs, .. } = &self.scratch;
        system.free_norm(rhs)
    }

    /// `b = h f(x, v) − M (v − v₀)`: minus the backward-Euler residual at the iterate.
    fn newton_rhs(&mut self, h: Real) {
        let Scratch { force, rhs, dv, .. } = &mut self.scratch;
        rhs.clear();
        rhs.extend(
            force
                .iter()
                .zip(dv.iter())
                .zip(&self.mass)
                .map(|((f, d), m)| f * h - d * *m),
        );
    }

    /// Solves the system for the unknown; contacts keep the prescription `constrain` gave them.
    /// Leaves the ground's impulse on each particle, `(A x − b)_y`, in `a_dv` for the contact
    /// release.
    fn solve(&mut self, unknown: Unknown) -> bool {
        let Scratch {
            system,
            multigrid,
            cg,
            rhs,
            dv,
            a_dv,
            delta,
            ..
        } = &mut self.scratch;
        multigrid.set_constraints(system);
        if let Unknown::Correction = unknown {
            delta.clear();
            delta.resize(rhs.len(), Vec3::zeros());
        }
        let x = match unknown {
            Unknown::VelocityChange => &mut *dv,
            Unknown::Correction => &mut *delta,
        };
        let stats = system.solve(
            multigrid,
            rhs,
            x,
            self.params.cg_tolerance,
            self.params.cg_max_iterations,
            cg,
        );
        self.counters.solves += 1;
        self.counters.cg_iterations += stats.iterations as u64;
        self.counters.unconverged += u64::from(!stats.converged);
        system.apply(&*x, a_dv);
        for (a, b) in a_dv.iter_mut().zip(rhs.iter()) {
            *a -= b;
        }
        if let Unknown::Correction = unknown {
            for (d, c) in dv.iter_mut().zip(delta.iter()) {
                *d += c;
            }
        }
        stats.converged
    }

    /// Cloth–cloth repulsion and friction on the step's end velocities `v₀ + Δv`.
    fn collide_self(&mut self, h: Real) {
        let Some(collider) = &mut self.collider else {
            return;
        };
        let Scratch { system, dv, xk, .. } = &mut self.scratch;
        let ClothState {
            positions: x,
            velocities: v0,
            ..
        } = &self.state;
        // `xk` is free once the Newton iterations are done: it holds the end velocities here.
        xk.clear();
        xk.extend(v0.iter().zip(dv.iter()).map(|(v, d)| v + d));
        let stats = collider.resolve(
            x,
            xk,
            &system.constraint,
            |i| x[i].y <= CONTACT_HEIGHT,
            h,
            self.fabric.friction,
        );
        // Only where an impulse acted, so that a step without contacts keeps its Δv bit for bit.
        for ((d, v), v0) in dv.iter_mut().zip(xk.iter()).zip(v0) {
            if *v != v0 + *d {
                *d = v - v0;
            }
        }
        self.counters.self_collision_pairs += stats.pairs;
        self.counters.self_collision_impulses += stats.impulses;
        self.counters.self_collision_unresolved += u64::from(stats.unresolved);
    }

    /// `v₁ = v₀ + Δv`, `x₁ = x₀ + h v₁`; particles that went through the ground stop on it.
    fn integrate(&mut self, h: Real) {
        let mu = self.fabric.friction;
        let Scratch { system, dv, .. } = &self.scratch;
        let ClothState {
            time,
            positions,
            velocities,
            acceleration,
        } = &mut self.state;
        *time += h;
        for ((((x, v), a), d), &c) in positions
            .iter_mut()
            .zip(velocities.iter_mut())
            .zip(acceleration.iter_mut())
            .zip(dv)
            .zip(&system.constraint)
        {
            *a = d / h;
            *v += d;
            *x += *v * h;
            // Driven points go exactly where they are told, whatever the ground.
            if x.y < 0.0 && c != Constraint::Fixed {
                // An inelastic impact: the normal velocity is lost and friction acts on the rest.
                let lost = (v.y.min(0.0) - x.y / h).abs();
                x.y = 0.0;
                v.y = v.y.max(0.0);
                *v = friction(*v, mu * lost);
            }
        }
    }

    /// Reports non-finite values, runaway speed and extreme strain.
    fn check(&self) -> Result<(), SimError> {
        let time = self.state.time;
        let diverged = |reason| Err(SimError::Diverged { time, reason });
        for (particle, (x, v)) in self
            .state
            .positions
            .iter()
            .zip(&self.state.velocities)
            .enumerate()
        {
            if !(x.iter().all(|c| c.is_finite()) && v.iter().all(|c| c.is_finite())) {
                return diverged(Divergence::NonFinite { particle });
            }
            let speed = v.norm();
            if speed > MAX_SPEED {
                return diverged(Divergence::Speed {
                    particle,
                    speed,
                    limit: MAX_SPEED,
                });
            }
        }
        let limit = self.params.max_strain;
        let x = &self.state.positions;
        for (spring, (&[a, b], &l0)) in self.springs.pairs[..self.springs.structural]
            .iter()
            .zip(&self.springs.rest)
            .enumerate()
        {
            let strain = ((x[a as usize] - x[b as usize]).norm() / l0 - 1.0).abs();
            if strain > limit {
                return diverged(Divergence::Strain {
                    spring,
                    strain,
                    limit,
                });
            }
        }
        Ok(())
    }
}

/// Where the driven points go within a frame: linearly from `start` to `end`.
struct DrivenPath<'a> {
    start: &'a [Vec3],
    end: &'a [Vec3],
}

impl DrivenPath<'_> {
    fn at(&self, k: usize, s: Real) -> Vec3 {
        if s >= 1.0 {
            self.end[k]
        } else {
            self.start[k] + (self.end[k] - self.start[k]) * s
        }
    }
}

/// The length of `v`'s tangential (x, z) part, from operations rounded the same on every machine
/// (the C library's `hypot` is not).
fn tangential_speed(v: Vec3) -> Real {
    (v.x * v.x + v.z * v.z).sqrt()
}

/// Reduces the tangential (x, z) part of `v` by up to `dv_max`, stopping it rather than
/// reversing it.
fn friction(v: Vec3, dv_max: Real) -> Vec3 {
    let speed = tangential_speed(v);
    if speed <= dv_max {
        Vec3::new(0.0, v.y, 0.0)
    } else {
        let scale = 1.0 - dv_max / speed;
        Vec3::new(v.x * scale, v.y, v.z * scale)
    }
}

/// Unit normals per particle from central differences along the grid lines.
fn compute_normals(grid: &ClothGrid, x: &[Vec3], out: &mut Vec<Vec3>) {
    out.clear();
    for j in 0..grid.nv {
        for i in 0..grid.nu {
            let du =
                x[grid.index((i + 1).min(grid.nu - 1), j)] - x[grid.index(i.saturating_sub(1), j)];
            let dv =
                x[grid.index(i, (j + 1).min(grid.nv - 1))] - x[grid.index(i, j.saturating_sub(1))];
            let n = dv.cross(&du);
            let len = n.norm();
            out.push(if len > 0.0 { n / len } else { Vec3::zeros() });
        }
    }
}
