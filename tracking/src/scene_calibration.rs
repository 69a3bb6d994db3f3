//! `calib = "calib/<camera>.yml"` in a scene: the calibration file's values put inline, so that
//! everything downstream (the core's scene loader, workers) sees a self-contained scene.

use std::path::Path;

use clothfit_cloth::math::Mat3;
use toml::{Table, Value};

use crate::calibration::read_calibration;
use crate::error::TrackingError;

/// `scene.toml` text (of the scene in `dir`, named `file` in errors) with every camera's
/// `calib` file read and replaced by `K`, `dist`, `R`, `t` (and `image_size` when the scene
/// leaves it out). Text without `calib` comes back unchanged.
pub fn inline_calibrations(dir: &Path, file: &Path, text: &str) -> Result<String, TrackingError> {
    if !text.contains("calib") {
        return Ok(text.to_string());
    }
    let bad = |field: String, reason: String| TrackingError::SceneField {
        path: file.to_owned(),
        field,
        reason,
    };
    // A malformed file is left to the scene loader, which reports TOML errors with positions.
    let Ok(mut table) = text.parse::<Table>() else {
        return Ok(text.to_string());
    };
    let Some(Value::Array(cameras)) = table.get_mut("camera") else {
        return Ok(text.to_string());
    };
    let mut changed = false;
    for (index, camera) in cameras.iter_mut().enumerate() {
        let Value::Table(camera) = camera else {
            continue;
        };
        let Some(calib) = camera.remove("calib") else {
            continue;
        };
        let field = |name: &str| format!("camera[{index}].{name}");
        let Value::String(rel) = calib else {
            return Err(bad(field("calib"), "must be a path string".into()));
        };
        for inline in ["K", "dist", "R", "t"] {
            if camera.contains_key(inline) {
                return Err(bad(
                    field(inline),
                    format!("given inline and by calib = {rel:?}; give one or the other"),
                ));
            }
        }
        let c = read_calibration(&dir.join(&rel))?;
        let rows = |m: &Mat3| {
            Value::Array(
                (0..3)
                    .map(|r| Value::Array((0..3).map(|k| Value::Float(m[(r, k)])).collect()))
                    .collect(),
            )
        };
        camera.insert("K".into(), rows(&c.k));
        camera.insert(
            "dist".into(),
            Value::Array(c.dist.iter().map(|&d| Value::Float(d)).collect()),
        );
        camera.insert("R".into(), rows(&c.r));
        camera.insert(
            "t".into(),
            Value::Array(c.t.iter().map(|&v| Value::Float(v)).collect()),
        );
        match (camera.get("image_size"), c.image_size) {
            (None, Some([w, h])) => {
                camera.insert(
                    "image_size".into(),
                    Value::Array(vec![Value::Integer(w.into()), Value::Integer(h.into())]),
                );
            }
            (Some(given), Some([w, h])) => {
                let expected =
                    Value::Array(vec![Value::Integer(w.into()), Value::Integer(h.into())]);
                if *given != expected {
                    return Err(bad(
                        field("image_size"),
                        format!("{given} differs from {rel}'s image_width/height [{w}, {h}]"),
                    ));
                }
            }
            _ => {}
        }
        changed = true;
    }
    Ok(if changed {
        toml::to_string(&table).map_err(|e| bad("camera".into(), e.to_string()))?
    } else {
        text.to_string()
    })
}
