use std::io::Write;
use std::path::Path;

use crate::math::{Real, Vec3};
use crate::scene::SceneError;

use super::csv::syntax;
use super::{create, read_text, write_error};

/// Writes a triangle mesh as Wavefront OBJ: `v` lines, `vt` lines when `uvs` is given (one per
/// vertex, so faces read `f a/a b/b c/c`), then 1-based `f` lines. Floats are written
/// shortest-round-trip, so [`read_obj`] gets the exact positions back.
pub fn write_obj(
    path: &Path,
    positions: &[Vec3],
    uvs: Option<&[(Real, Real)]>,
    triangles: &[[u32; 3]],
) -> Result<(), SceneError> {
    let invalid = |reason: String| SceneError::InvalidData {
        path: path.to_path_buf(),
        reason,
    };
    if let Some(uvs) = uvs {
        if uvs.len() != positions.len() {
            return Err(invalid(format!(
                "{} uvs for {} vertices",
                uvs.len(),
                positions.len()
            )));
        }
    }
    if let Some((k, t)) = triangles
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&v| v as usize >= positions.len()))
    {
        return Err(invalid(format!(
            "triangle {k} {t:?} indexes past {} vertices",
            positions.len()
        )));
    }
    let mut w = create(path)?;
    let mut write = || -> std::io::Result<()> {
        for p in positions {
            writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
        }
        for (u, v) in uvs.unwrap_or(&[]) {
            writeln!(w, "vt {u} {v}")?;
        }
        for t in triangles {
            let [a, b, c] = t.map(|i| i + 1);
            if uvs.is_some() {
                writeln!(w, "f {a}/{a} {b}/{b} {c}/{c}")?;
            } else {
                writeln!(w, "f {a} {b} {c}")?;
            }
        }
        w.flush()
    };
    write().map_err(write_error(path))
}

/// Reads the vertices and faces of an OBJ (other statements are ignored). Faces may use
/// `a`, `a/b`, `a/b/c` or `a//c` and negative (relative) indices; polygons become triangle fans.
pub fn read_obj(path: &Path) -> Result<(Vec<Vec3>, Vec<[u32; 3]>), SceneError> {
    let text = read_text(path)?;
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line_no = n + 1;
        let mut words = line.split('#').next().unwrap_or("").split_whitespace();
        match words.next() {
            Some("v") => {
                let coords: Vec<Real> = words
                    .take(3)
                    .map(|w| {
                        w.parse::<Real>()
                            .map_err(|_| syntax(path, line_no, format!("bad coordinate {w:?}")))
                    })
                    .collect::<Result<_, _>>()?;
                let [x, y, z] = coords[..] else {
                    return Err(syntax(path, line_no, "a vertex needs 3 coordinates".into()));
                };
                if !(x.is_finite() && y.is_finite() && z.is_finite()) {
                    return Err(syntax(
                        path,
                        line_no,
                        "vertex coordinate is not finite".into(),
                    ));
                }
                positions.push(Vec3::new(x, y, z));
            }
            Some("f") => {
                let corners: Vec<u32> = words
                    .map(|w| {
                        vertex_index(w, positions.len()).ok_or_else(|| {
                            syntax(
                                path,
                                line_no,
                                format!(
                                    "bad face vertex {w:?} ({} vertices so far)",
                                    positions.len()
                                ),
                            )
                        })
                    })
                    .collect::<Result<_, _>>()?;
                if corners.len() < 3 {
                    return Err(syntax(
                        path,
                        line_no,
                        "a face needs at least 3 vertices".into(),
                    ));
                }
                for k in 1..corners.len() - 1 {
                    triangles.push([corners[0], corners[k], corners[k + 1]]);
                }
            }
            _ => {}
        }
    }
    Ok((positions, triangles))
}

/// The 0-based vertex of a face token like `7`, `7/3`, `7//2` or `-1`, if it names a vertex
/// already defined.
fn vertex_index(token: &str, defined: usize) -> Option<u32> {
    let raw: i64 = token.split('/').next()?.parse().ok()?;
    let index = match raw {
        0 => return None,
        r if r > 0 => r - 1,
        r => defined as i64 + r,
    };
    (0..defined as i64)
        .contains(&index)
        .then(|| u32::try_from(index).ok())
        .flatten()
}
