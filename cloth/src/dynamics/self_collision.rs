//! Cloth–cloth contact after Bridson, Fedkiw and Anderson (2002), "Robust treatment of
//! collisions, contact and friction for cloth animation": after each implicit step, impulses
//! between a particle and a nearby triangle that does not contain it change the step's
//! velocities so that the pair ends the step no closer than the thickness, spread over the
//! triangle's corners by the barycentric weights of the closest point, with Coulomb friction
//! bounded by the normal impulse.

use crate::geometry::{closest_point_weights, Aabb, Bvh};
use crate::math::{Real, Vec3};
use crate::model::ClothGrid;

use super::params::SelfCollisionParams;
use super::system::Constraint;

/// Searches for contacts per step at most. Resolving one set of contacts can push a particle
/// into another triangle's reach, so the contacts are found again until a fresh set needs no
/// impulse.
const MAX_ROUNDS: usize = 4;

/// Gauss–Seidel sweeps over one set of contacts at most.
const MAX_SWEEPS: usize = 8;

/// A pair already closer than the thickness is pushed apart by this fraction of its overlap
/// per step (Bridson et al.'s 0.1): enough to restore the gap within a few steps without
/// the jump a full correction would give to a layer pressed flat.
const OVERLAP_RECOVERY: Real = 0.1;

/// A contact changes no particle's velocity by more than this times the relative normal
/// speed it wants; only a triangle levered about a driven corner reaches it.
const MAX_PUSH: Real = 2.0;

/// Velocity changes below this, m/s, are rounding; a sweep that makes only such changes ends
/// the passes.
const NEGLIGIBLE: Real = 1e-9;

/// Work done by self-collision, for the simulator's counters.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct CollisionStats {
    /// Particle–triangle pairs examined in the narrow phase.
    pub pairs: u64,
    /// Repulsion impulses applied.
    pub impulses: u64,
    /// Whether contacts were still violated after the last pass.
    pub unresolved: bool,
}

/// A particle near a triangle at the step's start.
#[derive(Clone, Copy, Debug)]
struct Contact {
    vertex: u32,
    corners: [u32; 3],
    weights: [Real; 3],
    /// From the closest point toward the particle.
    normal: Vec3,
    /// Distance at the step's start, m.
    distance: Real,
}

/// The self-collision stage of the simulator: the triangles, their tree and reusable buffers.
#[derive(Clone, Debug)]
pub(crate) struct SelfCollider {
    thickness: Real,
    triangles: Vec<[u32; 3]>,
    inv_mass: Vec<Real>,
    bvh: Bvh,
    /// Each particle's box over the step, widened by half the thickness.
    swept: Vec<Aabb>,
    /// How each particle may move: driven ones not at all, resting ones not into the ground.
    freedom: Vec<Constraint>,
    /// The least vertical velocity each particle can end the step with: the integrator stops
    /// a particle on the ground that the step would take through it.
    floor: Vec<Real>,
    contacts: Vec<Contact>,
}

impl SelfCollider {
    pub fn new(grid: &ClothGrid, mass: &[Real], params: &SelfCollisionParams) -> SelfCollider {
        let mut collider = SelfCollider::over(grid.triangles(), mass, params);
        // The tree is built once, on the flat cloth, and only refitted after: a patch that is
        // compact on the flat grid stays compact however the cloth folds (its springs see to
        // that), so the split by grid position stays a good one, and a refit costs a tenth
        // of a rebuild.
        let flat = grid.flat_positions(&Default::default());
        let triangles = &collider.triangles;
        collider.bvh.rebuild_with(triangles.len(), |k| {
            Aabb::around(triangles[k].map(|i| flat[i as usize]))
        });
        collider
    }

    /// A collider for any triangle mesh over particles of masses `mass`.
    fn over(triangles: Vec<[u32; 3]>, mass: &[Real], params: &SelfCollisionParams) -> SelfCollider {
        SelfCollider {
            thickness: params.thickness,
            triangles,
            inv_mass: mass
                .iter()
                .map(|&m| if m > 0.0 { 1.0 / m } else { 0.0 })
                .collect(),
            bvh: Bvh::default(),
            swept: Vec::new(),
            freedom: Vec::new(),
            floor: Vec::new(),
            contacts: Vec::new(),
        }
    }

    /// Changes the end-of-step velocities `v` of a step of `dt` seconds from positions `x` so
    /// that no particle ends it closer than the thickness to a triangle it is not part of,
    /// approaching one, or (if already closer) fails to move away from it. `constraint` is
    /// the step's solve constraints; `resting` tells particles that lie on the ground. `mu`
    /// is the Coulomb coefficient between layers.
    pub fn resolve(
        &mut self,
        x: &[Vec3],
        v: &mut [Vec3],
        constraint: &[Constraint],
        resting: impl Fn(usize) -> bool,
        dt: Real,
        mu: Real,
    ) -> CollisionStats {
        let mut stats = CollisionStats::default();
        self.freedom.clear();
        self.floor.clear();
        for (i, (&c, (xi, vi))) in constraint.iter().zip(x.iter().zip(v.iter())).enumerate() {
            if c == Constraint::Fixed {
                self.freedom.push(Constraint::Fixed);
                self.floor.push(Real::NEG_INFINITY);
                continue;
            }
            // Contacts see a particle that the step takes into the ground stopped on it, as
            // the integrator will stop it; else a layer falling onto a resting one would seem
            // to make room for whatever falls onto it.
            let floor = -xi.y / dt;
            self.floor.push(floor);
            let landing = vi.y < floor;
            self.freedom
                .push(if landing || c == Constraint::Ground || resting(i) {
                    Constraint::Ground
                } else {
                    Constraint::Free
                });
        }
        for round in 0..MAX_ROUNDS {
            self.find_contacts(x, v, dt);
            stats.pairs += self.contacts.len() as u64;
            let mut any = false;
            for _ in 0..MAX_SWEEPS {
                let mut changed = false;
                for k in 0..self.contacts.len() {
                    let contact = self.contacts[k];
                    if self.repel(&contact, v, dt, mu) {
                        stats.impulses += 1;
                        changed = true;
                    }
                }
                any |= changed;
                if !changed {
                    break;
                }
            }
            if !any {
                break;
            }
            stats.unresolved = round + 1 == MAX_ROUNDS;
        }
        stats
    }

    /// Fills `contacts` with the pairs whose swept boxes, from `x` to where `v` takes them,
    /// come within the thickness.
    fn find_contacts(&mut self, x: &[Vec3], v: &[Vec3], dt: Real) {
        // Each particle's path through the step, widened by half the thickness: a particle and
        // a triangle can come within the thickness only where their boxes overlap.
        let half = 0.5 * self.thickness;
        self.swept.clear();
        self.swept.extend(
            x.iter()
                .zip(v)
                .map(|(xi, vi)| Aabb::around([*xi, xi + vi * dt]).inflated(half)),
        );
        let (triangles, swept) = (&self.triangles, &self.swept);
        let triangle_box = |k: usize| {
            let [a, b, c] = triangles[k].map(|i| &swept[i as usize]);
            a.union(b).union(c)
        };
        if self.bvh.len() == triangles.len() {
            self.bvh.refit_with(triangle_box);
        } else {
            self.bvh.rebuild_with(triangles.len(), triangle_box);
        }
        self.contacts.clear();
        for (p, (xp, query)) in x.iter().zip(swept).enumerate() {
            let vertex = p as u32;
            let (contacts, floor) = (&mut self.contacts, &self.floor);
            self.bvh.for_each_overlap(query, |k| {
                let corners = triangles[k];
                if corners.contains(&vertex) {
                    return;
                }
                let [a, b, c] = corners.map(|i| &x[i as usize]);
                let weights = closest_point_weights(xp, a, b, c);
                let offset = xp - (a * weights[0] + b * weights[1] + c * weights[2]);
                let distance = offset.norm();
                let normal = if distance > 1e-12 {
                    offset / distance
                } else {
                    // On the triangle: no side to prefer, so keep the side it is heading to.
                    let n = (b - a).cross(&(c - a));
                    let vr = relative_velocity(floor, p, &corners, &weights, v);
                    let n = n / n.norm().max(Real::MIN_POSITIVE);
                    if vr.dot(&n) >= 0.0 {
                        n
                    } else {
                        -n
                    }
                };
                contacts.push(Contact {
                    vertex,
                    corners,
                    weights,
                    normal,
                    distance,
                });
            });
        }
    }

    /// Applies the repulsion and friction impulses of one contact to `v`; returns whether
    /// it changed anything.
    fn repel(&self, c: &Contact, v: &mut [Vec3], dt: Real, mu: Real) -> bool {
        let h = self.thickness;
        let p = c.vertex as usize;
        let n = c.normal;
        let relative = relative_velocity(&self.floor, p, &c.corners, &c.weights, v);
        let vn = relative.dot(&n);
        // The normal speed that leaves the pair at the thickness (or, when already closer, a
        // tenth of the way back to it) at the step's end.
        let gap = c.distance - h;
        let wanted = if gap < 0.0 {
            -OVERLAP_RECOVERY * gap / dt
        } else {
            -gap / dt
        };
        let dvn = wanted - vn;
        if dvn <= NEGLIGIBLE {
            return false;
        }
        // Relative normal speed gained per unit impulse: the vertex moves along +n, the
        // corners along −n, each by its inverse mass within what it may do.
        let response = self.response(c, &n);
        if response <= 0.0 {
            return false;
        }
        // Near a driven corner the lever can demand a large push of the one free corner;
        // a bounded push leaves the rest to the next pass and the next step.
        let largest = c
            .corners
            .iter()
            .zip(&c.weights)
            .fold(self.mobility(p, &n).norm(), |m, (&i, &w)| {
                m.max(w * self.mobility(i as usize, &-n).norm())
            });
        let impulse = (dvn / response).min(MAX_PUSH * dvn / largest);
        self.push(c, v, &(n * impulse));
        // Friction: the tangential relative velocity loses up to μ times the normal change,
        // and stops rather than reverses.
        if mu > 0.0 {
            let relative = relative_velocity(&self.floor, p, &c.corners, &c.weights, v);
            let tangential = relative - n * relative.dot(&n);
            let speed = tangential.norm();
            if speed > NEGLIGIBLE {
                let t = -tangential / speed;
                let response = self.response(c, &t);
                if response > 0.0 {
                    let slow = (mu * dvn).min(speed);
                    self.push(c, v, &(t * (slow / response)));
                }
            }
        }
        true
    }

    /// Relative speed along `dir` gained by an impulse of 1 N·s along `dir` on the vertex and
    /// its opposite on the triangle.
    fn response(&self, c: &Contact, dir: &Vec3) -> Real {
        let p = c.vertex as usize;
        let mut r = dir.dot(&self.mobility(p, dir));
        for (&i, &w) in c.corners.iter().zip(&c.weights) {
            r -= w * w * dir.dot(&self.mobility(i as usize, &-dir));
        }
        r
    }

    /// Velocity change of particle `i` per unit impulse `j`: zero for driven particles and
    /// for particles on the ground pushed down (the ground and its friction take it).
    #[inline]
    fn mobility(&self, i: usize, j: &Vec3) -> Vec3 {
        match self.freedom[i] {
            Constraint::Free => j * self.inv_mass[i],
            Constraint::Ground if j.y >= 0.0 => j * self.inv_mass[i],
            _ => Vec3::zeros(),
        }
    }

    /// Applies impulse `j` to the vertex and `−wᵢ j` to the triangle's corners.
    fn push(&self, c: &Contact, v: &mut [Vec3], j: &Vec3) {
        let p = c.vertex as usize;
        self.accelerate(p, v, &self.mobility(p, j));
        for (&i, &w) in c.corners.iter().zip(&c.weights) {
            self.accelerate(i as usize, v, &self.mobility(i as usize, &(-j * w)));
        }
    }

    /// Adds `dv` to particle `i`'s velocity as the step will end it: a lift of a particle
    /// headed into the ground starts from where the ground stops it.
    #[inline]
    fn accelerate(&self, i: usize, v: &mut [Vec3], dv: &Vec3) {
        let u = &mut v[i];
        if dv.y > 0.0 && u.y < self.floor[i] {
            u.y = self.floor[i];
        }
        *u += dv;
    }
}

/// Particle `i`'s velocity as the step will end it: no faster into the ground than reaches
/// it (`floor`, per particle, is the least vertical velocity it can end with).
#[inline]
fn velocity(floor: &[Real], i: usize, v: &[Vec3]) -> Vec3 {
    let u = v[i];
    Vec3::new(u.x, u.y.max(floor[i]), u.z)
}

/// The velocity of particle `p` relative to the point `Σ wᵢ xᵢ` of triangle `corners`.
#[inline]
fn relative_velocity(
    floor: &[Real],
    p: usize,
    corners: &[u32; 3],
    weights: &[Real; 3],
    v: &[Vec3],
) -> Vec3 {
    corners
        .iter()
        .zip(weights)
        .fold(velocity(floor, p, v), |r, (&i, &w)| {
            r - velocity(floor, i as usize, v) * w
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: Real = 0.01;
    const H: Real = 0.005;

    /// A triangle in y = 0 (particles 0–2) and a particle 3 above its centre at `height`.
    fn triangle_and_particle(height: Real) -> (SelfCollider, Vec<Vec3>) {
        let x = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.1, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 0.1),
            Vec3::new(0.03, height, 0.03),
        ];
        let params = SelfCollisionParams { thickness: H };
        (SelfCollider::over(vec![[0, 1, 2]], &[0.01; 4], &params), x)
    }

    fn momentum(v: &[Vec3]) -> Vec3 {
        v.iter().sum::<Vec3>() * 0.01
    }

    #[test]
    fn a_falling_particle_stops_at_the_thickness_above_a_resting_triangle() {
        let (mut c, x) = triangle_and_particle(0.02);
        let mut v = vec![
            Vec3::zeros(),
            Vec3::zeros(),
            Vec3::zeros(),
            Vec3::new(0.0, -3.0, 0.0),
        ];
        let free = [Constraint::Free; 4];
        let stats = c.resolve(&x, &mut v, &free, |i| i < 3, DT, 0.0);
        assert!(stats.impulses >= 1);
        let end = x[3].y + v[3].y * DT;
        assert!((end - H).abs() < 1e-12, "ends at {end} m");
        // The ground takes the triangle's share: it does not move.
        assert!(v[..3].iter().all(|v| *v == Vec3::zeros()), "{v:?}");
    }

    #[test]
    fn free_particles_share_the_impulse_and_keep_their_momentum() {
        let (mut c, x) = triangle_and_particle(0.01);
        let mut v = vec![
            Vec3::new(0.0, 0.5, 0.0),
            Vec3::new(0.0, 0.5, 0.0),
            Vec3::new(0.0, 0.5, 0.0),
            Vec3::new(0.2, -1.0, 0.0),
        ];
        let before = momentum(&v);
        let free = [Constraint::Free; 4];
        c.resolve(&x, &mut v, &free, |_| false, DT, 0.0);
        assert!((momentum(&v) - before).norm() < 1e-15, "momentum changed");
        let w = [0.4, 0.3, 0.3];
        let surface: Vec3 = (0..3).map(|k| (x[k] + v[k] * DT) * w[k]).sum();
        let gap = (x[3] + v[3] * DT - surface).y;
        assert!((gap - H).abs() < 1e-12, "gap {gap}");
        // Without friction the tangential motion is untouched.
        assert_eq!(v[3].x, 0.2);
    }

    #[test]
    fn friction_slows_sliding_by_at_most_mu_times_the_normal_change() {
        let (mut c, x) = triangle_and_particle(0.006);
        let slide = 0.3;
        let mut v = vec![
            Vec3::zeros(),
            Vec3::zeros(),
            Vec3::zeros(),
            Vec3::new(slide, -0.2, 0.0),
        ];
        let fixed = [
            Constraint::Fixed,
            Constraint::Fixed,
            Constraint::Fixed,
            Constraint::Free,
        ];
        c.resolve(&x, &mut v, &fixed, |_| false, DT, 0.5);
        // The normal speed changes from −0.2 to −0.1 (the gap of 1 mm closes in the step);
        // friction takes 0.5 × 0.1 of the sliding speed.
        assert!((v[3].y + 0.1).abs() < 1e-12, "{}", v[3].y);
        assert!((v[3].x - (slide - 0.05)).abs() < 1e-12, "{}", v[3].x);
        // A particle moving away is left alone.
        let mut away = vec![
            Vec3::zeros(),
            Vec3::zeros(),
            Vec3::zeros(),
            Vec3::new(slide, 0.2, 0.0),
        ];
        let stats = c.resolve(&x, &mut away, &fixed, |_| false, DT, 0.5);
        assert_eq!(stats.impulses, 0);
        assert_eq!(away[3], Vec3::new(slide, 0.2, 0.0));
    }

    #[test]
    fn a_particle_closer_than_the_thickness_is_eased_out() {
        let (mut c, x) = triangle_and_particle(0.001);
        let mut v = vec![Vec3::zeros(); 4];
        let fixed = [
            Constraint::Fixed,
            Constraint::Fixed,
            Constraint::Fixed,
            Constraint::Free,
        ];
        c.resolve(&x, &mut v, &fixed, |_| false, DT, 0.0);
        let expected = OVERLAP_RECOVERY * (H - 0.001) / DT;
        assert!(
            (v[3].y - expected).abs() < 1e-12,
            "{} vs {expected}",
            v[3].y
        );
    }
}
