//! Conversions between the API's messages and the core's types. Messages from the network are
//! checked on the way in: a bad value is a [`ConversionError`] naming the field.

use clothfit_cloth::dynamics::ClothState;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{Fabric, Pose};

use crate::generated as pb;

/// A message field that does not hold a usable value.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct ConversionError {
    /// The field's path in the request, e.g. `candidates[2].fabric.stretch`.
    pub field: String,
    pub reason: String,
}

impl ConversionError {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The same error one level down, under `parent` (`parent.field`).
    pub fn within(self, parent: &str) -> Self {
        Self {
            field: format!("{parent}.{}", self.field),
            reason: self.reason,
        }
    }
}

/// A required message field, or an error naming it.
pub fn required<'a, T>(value: &'a Option<T>, field: &str) -> Result<&'a T, ConversionError> {
    value
        .as_ref()
        .ok_or_else(|| ConversionError::new(field, "is missing"))
}

/// `value` when finite, or an error naming `field`.
pub fn finite(value: f64, field: &str) -> Result<f64, ConversionError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ConversionError::new(
            field,
            format!("must be finite, got {value}"),
        ))
    }
}

impl From<&Fabric> for pb::Fabric {
    fn from(f: &Fabric) -> Self {
        pb::Fabric {
            density: f.density,
            stretch: f.stretch,
            shear: f.shear,
            bend: f.bend,
            damping: f.damping,
            friction: f.friction,
            drag: f.drag,
        }
    }
}

impl TryFrom<&pb::Fabric> for Fabric {
    type Error = ConversionError;

    fn try_from(f: &pb::Fabric) -> Result<Self, Self::Error> {
        let fabric = Fabric {
            density: f.density,
            stretch: f.stretch,
            shear: f.shear,
            bend: f.bend,
            damping: f.damping,
            friction: f.friction,
            drag: f.drag,
        };
        fabric
            .validate()
            .map_err(|(param, reason)| ConversionError::new(param.name(), reason))?;
        Ok(fabric)
    }
}

impl From<&Vec3> for pb::Vec3 {
    fn from(v: &Vec3) -> Self {
        pb::Vec3 {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

impl TryFrom<&pb::Vec3> for Vec3 {
    type Error = ConversionError;

    fn try_from(v: &pb::Vec3) -> Result<Self, Self::Error> {
        Ok(Vec3::new(
            finite(v.x, "x")?,
            finite(v.y, "y")?,
            finite(v.z, "z")?,
        ))
    }
}

impl From<&Pose> for pb::Pose {
    fn from(p: &Pose) -> Self {
        pb::Pose {
            origin: Some(pb::Vec3 {
                x: p.origin[0],
                y: p.origin[1],
                z: p.origin[2],
            }),
            yaw_deg: p.yaw_deg,
        }
    }
}

impl TryFrom<&pb::Pose> for Pose {
    type Error = ConversionError;

    fn try_from(p: &pb::Pose) -> Result<Self, Self::Error> {
        let origin =
            Vec3::try_from(required(&p.origin, "origin")?).map_err(|e| e.within("origin"))?;
        Ok(Pose {
            origin: [origin.x, origin.y, origin.z],
            yaw_deg: finite(p.yaw_deg, "yaw_deg")?,
        })
    }
}

impl From<&ClothState> for pb::ClothState {
    fn from(s: &ClothState) -> Self {
        let flat = |v: &[Vec3]| v.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        pb::ClothState {
            time: s.time,
            positions: flat(&s.positions),
            velocities: flat(&s.velocities),
            accelerations: flat(&s.acceleration),
        }
    }
}

impl pb::ClothState {
    /// The state as the core's, checked to hold `particles` particles of finite values.
    pub fn to_core(&self, particles: usize) -> Result<ClothState, ConversionError> {
        let vectors = |flat: &[f64], field: &str| {
            if flat.len() != 3 * particles {
                return Err(ConversionError::new(
                    field,
                    format!(
                        "has {} values, expected 3 per particle ({})",
                        flat.len(),
                        3 * particles
                    ),
                ));
            }
            if let Some(k) = flat.iter().position(|v| !v.is_finite()) {
                return Err(ConversionError::new(
                    format!("{field}[{k}]"),
                    format!("must be finite, got {}", flat[k]),
                ));
            }
            Ok(flat
                .chunks_exact(3)
                .map(|c| Vec3::new(c[0], c[1], c[2]))
                .collect())
        };
        Ok(ClothState {
            time: finite(self.time, "time")?,
            positions: vectors(&self.positions, "positions")?,
            velocities: vectors(&self.velocities, "velocities")?,
            acceleration: vectors(&self.accelerations, "accelerations")?,
        })
    }
}

/// A message's content hash: hex SHA-256 of its encoding. Scenes and cloth states are known
/// by it between the coordinator and its workers.
pub fn content_id(message: &impl prost::Message) -> String {
    use sha2::{Digest, Sha256};
    let digest = Sha256::digest(message.encode_to_vec());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Decodes `values` (frame-major, `per_frame` to a frame) into per-frame rows.
pub fn frames_of<T: Clone>(values: &[T], per_frame: usize) -> Vec<Vec<T>> {
    if per_frame == 0 {
        return Vec::new();
    }
    values.chunks(per_frame).map(<[T]>::to_vec).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fabric_round_trips_and_bad_values_name_the_field() {
        let fabric = Fabric {
            stretch: 812.5,
            ..Fabric::default()
        };
        assert_eq!(Fabric::try_from(&pb::Fabric::from(&fabric)), Ok(fabric));
        let mut bad = pb::Fabric::from(&fabric);
        bad.bend = f64::NAN;
        let err = Fabric::try_from(&bad).expect_err("NaN bend");
        assert_eq!(err.field, "bend");
    }

    #[test]
    fn a_cloth_state_round_trips_bit_for_bit_and_bad_ones_name_the_field() {
        let mut state = ClothState::at_rest(vec![Vec3::new(0.1, 0.0, -0.3); 4]);
        state.velocities[2] = Vec3::new(1.0 / 3.0, -2.5e-17, 7.0);
        state.acceleration[3] = Vec3::new(0.0, -9.81, 1e300);
        state.time = 0.125;
        let wire = pb::ClothState::from(&state);
        assert_eq!(wire.to_core(4), Ok(state));
        assert_eq!(content_id(&wire), content_id(&wire.clone()));
        assert_eq!(wire.to_core(5).expect_err("wrong size").field, "positions");
        let mut bad = wire;
        bad.velocities[4] = f64::NAN;
        assert_eq!(bad.to_core(4).expect_err("NaN").field, "velocities[4]");
    }

    #[test]
    fn pose_needs_an_origin() {
        let err = Pose::try_from(&pb::Pose {
            origin: None,
            yaw_deg: 0.0,
        })
        .expect_err("no origin");
        assert_eq!(err.field, "origin");
        let err = Pose::try_from(&pb::Pose {
            origin: Some(pb::Vec3 {
                x: 0.0,
                y: f64::INFINITY,
                z: 0.0,
            }),
            yaw_deg: 0.0,
        })
        .expect_err("infinite y");
        assert_eq!(err.to_string(), "origin.y: must be finite, got inf");
    }
}
