use std::path::PathBuf;

use crate::math::Real;
use crate::tracks::AttractorSettings;

/// A scene's `[tracking]` table: which tracks file pulls on the cloth, how hard, and how much
/// it counts in the fit error.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackingSettings {
    /// The tracks file, relative to the scene directory (only plain components, so that it
    /// can travel with the scene), e.g. `tracks/reference.json`.
    pub tracks: PathBuf,
    /// The law, stiffness and softening of every observation's attractor; stiffness 0 pulls
    /// on nothing.
    pub attractor: AttractorSettings,
    /// Per metre: the weight of the tracked surface points' mean distance from their targets
    /// in each frame's fit error (see `ForwardRun::track_error`); 0 leaves the fit error the
    /// silhouettes' alone.
    pub score: Real,
}
