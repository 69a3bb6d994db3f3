//! The literal layout of `scene.toml` (see `docs/scene-format.md`): what serde reads and writes.
//! Checks beyond types live in `validate.rs`.

use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;

use serde::de::{self, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::dynamics::AttractionLaw;
use crate::math::Real;
use crate::model::Fabric;

use super::scene_camera::CameraUse;

/// The whole file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SceneFile {
    pub scene: SceneTable,
    pub cloth: ClothTable,
    #[serde(default)]
    pub fabric: Fabric,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<FitTable>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub simulation: Option<SimulationTable>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub driven: Vec<DrivenTable>,
    #[serde(default, rename = "camera")]
    pub cameras: Vec<CameraTable>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracking: Option<TrackingTable>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub silhouette_pull: Option<SilhouettePullTable>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub print: Option<PrintTable>,
}

/// `[scene]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SceneTable {
    pub name: String,
    pub fps: Real,
    pub frames: u32,
    #[serde(default = "default_gravity")]
    pub gravity: [Real; 3],
}

fn default_gravity() -> [Real; 3] {
    [0.0, -9.81, 0.0]
}

/// `[cloth]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ClothTable {
    pub size: [Real; 2],
    pub resolution: [usize; 2],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<[Real; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_deg: Option<Real>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial: Option<InitialMode>,
    /// Cloth–cloth contact; absent means off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub self_collision: Option<bool>,
    /// Collision thickness, m; absent means `SelfCollisionParams::DEFAULT_THICKNESS`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thickness: Option<Real>,
}

/// `initial = "estimate"`: the only value, so that a typo is a parse error naming the variant.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum InitialMode {
    Estimate,
}

/// `[fit]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FitTable {
    /// Keyed by parameter name; a map (not a struct) so an unknown name gets our own error.
    #[serde(default)]
    pub bounds: BTreeMap<String, BoundsTable>,
}

/// One `[fit.bounds]` entry.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct BoundsTable {
    pub min: Real,
    pub max: Real,
    #[serde(default)]
    pub log: bool,
}

/// `[simulation]`, our own table; every field defaults to `SimParams::default()`.
/// Integers are read wide so that 0 or a negative value gets a range error naming the field.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SimulationTable {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub substeps: Option<SubstepsValue>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_substeps: Option<i64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cg_tolerance: Option<Real>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cg_max_iterations: Option<i64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_strain: Option<Real>,
}

/// `substeps = 4` or `substeps = "adaptive"`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum SubstepsValue {
    Count(i64),
    Adaptive,
}

impl Serialize for SubstepsValue {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            SubstepsValue::Count(n) => s.serialize_i64(*n),
            SubstepsValue::Adaptive => s.serialize_str("adaptive"),
        }
    }
}

impl<'de> Deserialize<'de> for SubstepsValue {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl Visitor<'_> for V {
            type Value = SubstepsValue;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an integer >= 1 or \"adaptive\"")
            }
            fn visit_i64<E: de::Error>(self, n: i64) -> Result<SubstepsValue, E> {
                Ok(SubstepsValue::Count(n))
            }
            fn visit_u64<E: de::Error>(self, n: u64) -> Result<SubstepsValue, E> {
                i64::try_from(n)
                    .map(SubstepsValue::Count)
                    .map_err(|_| E::invalid_value(de::Unexpected::Unsigned(n), &self))
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<SubstepsValue, E> {
                if s == "adaptive" {
                    Ok(SubstepsValue::Adaptive)
                } else {
                    Err(E::invalid_value(de::Unexpected::Str(s), &self))
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// One `[[driven]]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct DrivenTable {
    pub particle: [usize; 2],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<PathBuf>,
}

/// One `[[camera]]`. `K`, `R` and `t` are optional only because `calib` may replace them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CameraTable {
    pub name: String,
    pub image_size: [u32; 2],
    #[serde(rename = "K", default, skip_serializing_if = "Option::is_none")]
    pub k: Option<[[Real; 3]; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dist: Option<[Real; 5]>,
    #[serde(rename = "R", default, skip_serializing_if = "Option::is_none")]
    pub r: Option<[[Real; 3]; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t: Option<[Real; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calib: Option<String>,
    #[serde(rename = "use", default)]
    pub usage: CameraUse,
}

/// `[tracking]`: tracked features that pull on the cloth (attraction springs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TrackingTable {
    /// The tracks file, relative to the scene directory.
    pub tracks: PathBuf,
    #[serde(default)]
    pub law: LawName,
    pub stiffness: Real,
    /// m; absent means `Attractor::DEFAULT_SOFTENING`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub softening: Option<Real>,
    /// N; absent means `AttractorSettings::DEFAULT_MAX_FORCE`, `inf` no cap.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_force: Option<Real>,
    /// 1/m; absent means 0: the tracks pull but do not score.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<Real>,
}

/// `[silhouette_pull]`: cloth seen off the observed silhouettes is pulled back toward them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SilhouettePullTable {
    /// 1/s²: stiffness per unit mass.
    pub rate: Real,
    /// px; absent means `SilhouettePull::DEFAULT_REACH`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reach: Option<u32>,
}

/// `[print]`: the cloth's print scores in the fit error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PrintTable {
    /// The print masks' directory, relative to the scene directory.
    pub masks: PathBuf,
    pub weight: Real,
}

/// `law = "linear" | "reciprocal" | "inverse-square"`: the names of `AttractionLaw`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum LawName {
    #[default]
    Linear,
    Reciprocal,
    InverseSquare,
}

impl From<LawName> for AttractionLaw {
    fn from(law: LawName) -> AttractionLaw {
        match law {
            LawName::Linear => AttractionLaw::Linear,
            LawName::Reciprocal => AttractionLaw::Reciprocal,
            LawName::InverseSquare => AttractionLaw::InverseSquare,
        }
    }
}

impl From<AttractionLaw> for LawName {
    fn from(law: AttractionLaw) -> LawName {
        match law {
            AttractionLaw::Linear => LawName::Linear,
            AttractionLaw::Reciprocal => LawName::Reciprocal,
            AttractionLaw::InverseSquare => LawName::InverseSquare,
        }
    }
}
