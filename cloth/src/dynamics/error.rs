use crate::math::Real;

/// Why a simulation was judged to have diverged.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Divergence {
    #[error("particle {particle} has a non-finite position or velocity")]
    NonFinite { particle: usize },
    #[error("spring {spring} is strained by {strain:.3} (limit {limit})")]
    Strain {
        spring: usize,
        strain: Real,
        limit: Real,
    },
    #[error("particle {particle} moves at {speed:.3e} m/s (limit {limit:.0e} m/s)")]
    Speed {
        particle: usize,
        speed: Real,
        limit: Real,
    },
}

/// A simulation that could not go on. The simulator's state is then unspecified: callers keep
/// the last good state themselves.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    #[error("simulation diverged at t = {time:.4} s: {reason}")]
    Diverged { time: Real, reason: Divergence },
    #[error("expected {expected} driven-point targets, got {got}")]
    TargetCount { expected: usize, got: usize },
    #[error("driven-point target {index} is not finite")]
    NonFiniteTarget { index: usize },
    #[error("attractor {index} is invalid: {reason}")]
    InvalidAttractor {
        index: usize,
        #[source]
        reason: AttractorError,
    },
}

/// What is wrong with an [`Attractor`](super::Attractor).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AttractorError {
    #[error("particle {particle} is not on a cloth of {particles} particles")]
    ParticleOutOfRange { particle: usize, particles: usize },
    #[error("its triangle names a particle twice")]
    RepeatedParticle,
    #[error("weights {weights:?} are not barycentric (each >= 0, summing to 1)")]
    NotBarycentric { weights: [Real; 3] },
    #[error("stiffness {stiffness} is not finite and >= 0")]
    BadStiffness { stiffness: Real },
    #[error("softening distance {softening} m is not finite and > 0")]
    BadSoftening { softening: Real },
    #[error("force cap {max_force} N is not > 0")]
    BadMaxForce { max_force: Real },
    #[error("its target is not finite")]
    NonFiniteTarget,
    #[error("its ray has no direction")]
    ZeroDirection,
}
