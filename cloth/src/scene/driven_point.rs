use std::path::PathBuf;

/// A grid particle whose position per frame is prescribed rather than simulated.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DrivenPoint {
    /// `(i, j)`: i along u, j along v.
    pub particle: (usize, usize),
    /// Particle index in the grid, `j * nu + i`.
    pub index: usize,
    /// Known trajectory (CSV `frame,x,y,z`), relative to the scene directory; `None` when the
    /// fit must find the motion.
    pub trajectory: Option<PathBuf>,
}
