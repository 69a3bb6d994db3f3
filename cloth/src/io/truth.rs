//! Ground-truth files of synthetic scenes: `truth/fabric.toml` and `truth/driven.csv`.

use std::io::Write;
use std::path::Path;

use crate::math::Vec3;
use crate::model::Fabric;
use crate::scene::SceneError;

use super::csv::{rows, syntax};
use super::{create, read_text, write_error};

const DRIVEN_HEADER: [&str; 5] = ["frame", "index", "x", "y", "z"];

/// Writes the fabric that generated a scene (all seven parameters) as TOML.
pub fn write_truth_fabric(path: &Path, fabric: &Fabric) -> Result<(), SceneError> {
    // A flat table of seven floats always serialises.
    let text = toml::to_string(fabric).expect("a fabric is always representable as TOML");
    let mut w = create(path)?;
    w.write_all(text.as_bytes())
        .and_then(|()| w.flush())
        .map_err(write_error(path))
}

/// Reads a fabric written by [`write_truth_fabric`] (omitted fields take defaults; unknown ones
/// are rejected) and checks it.
pub fn read_truth_fabric(path: &Path) -> Result<Fabric, SceneError> {
    let text = read_text(path)?;
    let fabric: Fabric =
        toml::from_str(&text).map_err(|e| crate::scene::parse_error(&text, path, &e))?;
    fabric
        .validate()
        .map_err(|(param, reason)| SceneError::InvalidFabric {
            file: path.to_path_buf(),
            param,
            value: fabric.get(param),
            reason,
        })?;
    Ok(fabric)
}

/// Writes true driven-point positions, `positions[frame][index]` with `index` the point's place
/// in `[[driven]]`, as CSV `frame,index,x,y,z`.
pub fn write_truth_driven(path: &Path, positions: &[Vec<Vec3>]) -> Result<(), SceneError> {
    let mut w = create(path)?;
    let mut write = || -> std::io::Result<()> {
        writeln!(w, "{}", DRIVEN_HEADER.join(","))?;
        for (frame, points) in positions.iter().enumerate() {
            for (index, p) in points.iter().enumerate() {
                writeln!(w, "{frame},{index},{},{},{}", p.x, p.y, p.z)?;
            }
        }
        w.flush()
    };
    write().map_err(write_error(path))
}

/// Reads `truth/driven.csv` back into `positions[frame][index]`. Rows may come in any order,
/// but every frame up to the last must have every index up to the largest, exactly once.
pub fn read_truth_driven(path: &Path) -> Result<Vec<Vec<Vec3>>, SceneError> {
    let text = read_text(path)?;
    let mut samples = Vec::new();
    for row in rows(path, &text, &DRIVEN_HEADER)? {
        let frame = row.uint(path, 0, "frame")?;
        let index = row.uint(path, 1, "index")? as usize;
        let p = Vec3::new(
            row.real(path, 2, "x")?,
            row.real(path, 3, "y")?,
            row.real(path, 4, "z")?,
        );
        if !p.iter().all(|v| v.is_finite()) {
            return Err(SceneError::NonFiniteSample {
                path: path.to_path_buf(),
                line: row.line,
                frame,
            });
        }
        samples.push((row.line, frame, index, p));
    }
    let frames = samples.iter().map(|s| s.1 as usize + 1).max().unwrap_or(0);
    let points = samples.iter().map(|s| s.2 + 1).max().unwrap_or(0);
    let mut table: Vec<Vec<Option<Vec3>>> = vec![vec![None; points]; frames];
    for (line, frame, index, p) in samples {
        let slot = &mut table[frame as usize][index];
        if slot.is_some() {
            return Err(syntax(
                path,
                line,
                format!("frame {frame}, index {index} appears twice"),
            ));
        }
        *slot = Some(p);
    }
    table
        .into_iter()
        .enumerate()
        .map(|(frame, row)| {
            let frame = frame as u32;
            if row.iter().all(Option::is_none) {
                return Err(SceneError::MissingFrame {
                    path: path.to_path_buf(),
                    frame,
                });
            }
            row.into_iter()
                .enumerate()
                .map(|(index, p)| {
                    p.ok_or(SceneError::MissingSample {
                        path: path.to_path_buf(),
                        frame,
                        index,
                    })
                })
                .collect()
        })
        .collect()
}
