use crate::math::{Real, Vec3};

/// The dynamic state of a cloth: everything a simulation needs to continue from here.
#[derive(Clone, Debug, PartialEq)]
pub struct ClothState {
    /// Simulated time, s.
    pub time: Real,
    /// Particle positions, m, in grid index order.
    pub positions: Vec<Vec3>,
    /// Particle velocities, m/s.
    pub velocities: Vec<Vec3>,
    /// The last step's acceleration, m/s². Only a starting guess for the next linear solve:
    /// it speeds the solve up and changes its result by no more than the solver's tolerance.
    pub acceleration: Vec<Vec3>,
}

impl ClothState {
    /// A cloth at rest at `positions`.
    pub fn at_rest(positions: Vec<Vec3>) -> ClothState {
        let velocities = vec![Vec3::zeros(); positions.len()];
        let acceleration = velocities.clone();
        ClothState {
            time: 0.0,
            positions,
            velocities,
            acceleration,
        }
    }

    /// Copies `other` into `self` without reallocating when sizes match.
    pub fn copy_from(&mut self, other: &ClothState) {
        self.time = other.time;
        self.positions.clone_from(&other.positions);
        self.velocities.clone_from(&other.velocities);
        self.acceleration.clone_from(&other.acceleration);
    }
}
