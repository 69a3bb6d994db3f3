use crate::math::Real;

/// A scene's `[silhouette_pull]` table: weak, non-physical springs that pull each particle a
/// fit camera sees off that camera's observed silhouette (further off than the simulated
/// cloth's own silhouette puts it) toward the nearest observed pixel.
///
/// Silhouettes say where the cloth is but not which particle is where, so a simulation that
/// strays a little while its outline still agrees keeps straying: nothing in the physics
/// brings the cloth back. The pull does, a frame at a time, where the outline shows it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SilhouettePull {
    /// Stiffness per unit mass, 1/s²: a particle of mass m whose image is off the silhouette
    /// is pulled toward the ray through the silhouette's nearest pixel with a zero-length
    /// spring of stiffness m × rate (N/m), so that a cloth of any resolution or density
    /// responds alike.
    pub rate: Real,
    /// How far around a particle's image, px, the nearest silhouette pixel is looked for; a
    /// particle further off pulls on nothing (the cloth there is lost, not astray).
    pub reach: u32,
}

impl SilhouettePull {
    /// The reach unless set otherwise, px.
    pub const DEFAULT_REACH: u32 = 32;
}
