//! Tracked features as data: what a tracker saw, frame by frame, in a form the simulator can
//! pull toward. Trackers (the OpenCV shell) write [`Tracks`]; the fit turns each frame's
//! observations into [`Attractor`](crate::dynamics::Attractor)s. Workers only ever see this
//! data, never images.

mod attach;
mod file;

pub use attach::{frame_attractors, AttractorSettings};
pub use file::{parse_tracks, read_tracks, write_tracks, TracksError};

use serde::{Deserialize, Serialize};

use crate::math::Real;

/// Every observation of every frame made by one tracking method.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tracks {
    /// The method that made them, e.g. `"reference"` or `"lk-uvless"`.
    pub method: String,
    /// `frames[f]` holds frame f's observations; frame 0 usually has none (the cloth lies flat
    /// where it starts). Frames past the end hold none.
    pub frames: Vec<Vec<Observation>>,
}

impl Tracks {
    /// Frame `frame`'s observations (none past the end).
    pub fn frame(&self, frame: u32) -> &[Observation] {
        self.frames
            .get(frame as usize)
            .map(Vec::as_slice)
            .unwrap_or(&[])
    }

    /// Observations over all frames.
    pub fn len(&self) -> usize {
        self.frames.iter().map(Vec::len).sum()
    }

    /// True when no frame has an observation.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One feature seen in one frame: which point of the cloth it is, and where it was seen.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Observation {
    /// The tracker's id of the feature, stable across frames where the method keeps identities
    /// (for plots and error reports only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feature: Option<u32>,
    pub anchor: Anchor,
    pub target: Target,
}

/// Which point of the cloth surface an observation belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Anchor {
    /// The point of the print that lay at world `(x, z)` on the ground at frame 0. The fit maps
    /// it into the cloth's (u, v) through the initial pose, which may itself be estimated.
    Rest { x: Real, z: Real },
    /// Unknown in (u, v): the point where this ray met the cloth at the previous frame (a camera
    /// ray through the feature there). The simulator casts it against its own cloth when the
    /// frame starts ("uv-less" tracking).
    PreviousRay {
        origin: [Real; 3],
        direction: [Real; 3],
    },
}

/// Where the feature was seen this frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Target {
    /// A triangulated 3-D marker, m.
    Point { position: [Real; 3] },
    /// The camera ray through the feature's image point.
    Ray {
        origin: [Real; 3],
        direction: [Real; 3],
    },
}
