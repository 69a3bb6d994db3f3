use crate::math::Real;

/// How many implicit-Euler substeps make up one video frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Substeps {
    /// Always this many (≥ 1).
    Fixed(u32),
    /// Start at one step per frame and halve the step where it fails its accuracy checks
    /// (excess strain change, unconverged solve), down to `1/max` of a frame.
    Adaptive { max: u32 },
}

/// Integrator settings. Plain data with defaults that suit 20×20 to 80×80 grids at 25 fps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimParams {
    /// Substeps per frame. Default fixed 4: more is more accurate and proportionally slower.
    pub substeps: Substeps,
    /// Relative residual at which the conjugate-gradient solve stops, measured in the Jacobi
    /// norm `rᵀ D⁻¹ r` (D the system's diagonal) whatever preconditions the solve. Default
    /// 3e-4, where the solver's error moves the cloth less than a millimetre of noise on a
    /// driven point does (README, "The linear solver's tolerance"); larger is faster and less
    /// accurate.
    pub cg_tolerance: Real,
    /// Cap on conjugate-gradient iterations per solve. Default 200.
    pub cg_max_iterations: u32,
    /// Largest spring strain (|l/L − 1|) still considered sane; beyond it the simulation is
    /// reported as diverged. Default 4.
    pub max_strain: Real,
    /// Cloth–cloth contact; `None` (the default) leaves the cloth free to pass through
    /// itself and runs none of the contact code.
    pub self_collision: Option<SelfCollisionParams>,
}

/// Settings of self-collision: proximity repulsion between each particle and the triangles
/// that do not contain it, after Bridson, Fedkiw and Anderson (2002). Friction between layers
/// uses the fabric's `friction`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelfCollisionParams {
    /// The cloth's collision thickness `h`, m, finite and > 0: layers are kept this far apart.
    /// Default 5 mm. Raising it keeps layers apart more robustly against fast motion but
    /// makes folds puffier and finds more pairs; it should stay well below the particle
    /// spacing, or neighbouring particles a ring apart repel each other.
    pub thickness: Real,
}

impl SelfCollisionParams {
    /// Thickness unless set otherwise, m.
    pub const DEFAULT_THICKNESS: Real = 0.005;
}

impl Default for SelfCollisionParams {
    fn default() -> Self {
        SelfCollisionParams {
            thickness: SelfCollisionParams::DEFAULT_THICKNESS,
        }
    }
}

impl Default for SimParams {
    fn default() -> Self {
        SimParams {
            substeps: Substeps::Fixed(4),
            cg_tolerance: 3e-4,
            cg_max_iterations: 200,
            max_strain: 4.0,
            self_collision: None,
        }
    }
}
