use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::math::Real;
use crate::model::{Fabric, Pose};

use super::CameraUse;

/// `result.json` (see `docs/scene-format.md`). Serde only: the binary picks the JSON library.
///
/// Reading is lenient about fields added by newer writers (no `deny_unknown_fields`), since
/// results are archived and read back by other programs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// The scene's name.
    pub scene: String,
    /// Every fabric parameter, fitted or fixed.
    pub fabric: Fabric,
    /// The pose the cloth started in (given, or estimated from frame 0).
    pub initial_pose: Pose,
    pub frames: Vec<FrameResult>,
    /// Sum of the frames' `error`.
    pub total_error: Real,
    /// Simulations run by the fit.
    pub evaluations: u64,
    pub wall_seconds: Real,
    pub workers: u32,
}

/// One frame of a [`RunResult`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameResult {
    pub frame: u32,
    /// Driven-point positions (world, metres), in `[[driven]]` order.
    pub driven: Vec<[Real; 3]>,
    /// XOR pixels over observed pixels, summed over the fit cameras.
    pub error: Real,
    /// Per camera, fit and validate alike; a `BTreeMap` so the JSON's key order is stable.
    pub cameras: BTreeMap<String, CameraScore>,
}

/// One camera's score in one frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraScore {
    /// XOR pixel count over the observed silhouette's pixel count.
    pub xor: Real,
    /// Intersection over union.
    pub iou: Real,
    /// Written only for validation cameras (`"use": "validate"`), as the format shows; read as
    /// `fit` when absent.
    #[serde(rename = "use", default, skip_serializing_if = "CameraUse::is_fit")]
    pub usage: CameraUse,
}
