use std::path::PathBuf;

use crate::math::Real;

/// A scene's `[print]` table: the cloth's print as the fit cameras saw it, which scores in the
/// fit error beside the silhouettes.
///
/// A silhouette says where the cloth is, not which part of it is where: a corner folded onto
/// the cloth, or a cloth shifted within its own outline, leaves it unchanged. The print does
/// not, and it is read off frame 0 of the same footage, so it carries no drift from frame to
/// frame as tracks do.
#[derive(Clone, Debug, PartialEq)]
pub struct PrintSettings {
    /// The directory of print masks, relative to the scene directory (only plain components,
    /// so that it can travel with the scene): `<masks>/<camera>/NNNNNN.png` for every fit
    /// camera and frame, set where the cloth shows its print (`clothfit print` writes them).
    pub masks: PathBuf,
    /// The weight of the print's normalised XOR, summed over the fit cameras, in each frame's
    /// fit error.
    pub weight: Real,
}

impl PrintSettings {
    /// The weight synthetic scenes are written with: the best of the weights measured (README,
    /// "The print").
    pub const SUGGESTED_WEIGHT: Real = 0.2;
    /// A pixel of a colour frame is print where `(max − min) / max` of its channels exceeds
    /// this: the synthetic print's dots are at least 0.6, its base about 0.09.
    pub const SATURATION: Real = 0.35;
}
