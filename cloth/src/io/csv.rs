//! The tiny CSV dialect of trajectories and truth tables: a header line, then comma-separated
//! numbers. Hand-rolled because the files are ours and the crate stays dependency-light.

use std::path::Path;

use crate::math::Real;
use crate::scene::SceneError;

/// One data row: its 1-based line number and fields.
pub(crate) struct Row<'a> {
    pub line: usize,
    pub fields: Vec<&'a str>,
}

/// The data rows of `text` after checking its header is exactly `header` (spaces ignored).
/// Blank lines are skipped.
pub(crate) fn rows<'a>(
    path: &Path,
    text: &'a str,
    header: &[&str],
) -> Result<Vec<Row<'a>>, SceneError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let expected = header.join(",");
    match lines.next() {
        Some((_, first)) if first.split(',').map(str::trim).eq(header.iter().copied()) => {}
        Some((n, first)) => {
            return Err(syntax(
                path,
                n + 1,
                format!("header {:?} should be {expected:?}", first.trim()),
            ))
        }
        None => {
            return Err(syntax(
                path,
                1,
                format!("empty file, expected header {expected:?}"),
            ))
        }
    }
    lines
        .map(|(n, l)| {
            let fields: Vec<&str> = l.split(',').map(str::trim).collect();
            if fields.len() == header.len() {
                Ok(Row {
                    line: n + 1,
                    fields,
                })
            } else {
                Err(syntax(
                    path,
                    n + 1,
                    format!(
                        "{} fields, expected {} ({expected})",
                        fields.len(),
                        header.len()
                    ),
                ))
            }
        })
        .collect()
}

impl Row<'_> {
    /// Field `k` as an unsigned integer named `name`.
    pub fn uint(&self, path: &Path, k: usize, name: &str) -> Result<u32, SceneError> {
        self.fields[k].parse().map_err(|_| {
            syntax(
                path,
                self.line,
                format!("{name} {:?} is not a non-negative integer", self.fields[k]),
            )
        })
    }

    /// Field `k` as a number named `name` (finiteness is the caller's check).
    pub fn real(&self, path: &Path, k: usize, name: &str) -> Result<Real, SceneError> {
        self.fields[k].parse().map_err(|_| {
            syntax(
                path,
                self.line,
                format!("{name} {:?} is not a number", self.fields[k]),
            )
        })
    }
}

pub(crate) fn syntax(path: &Path, line: usize, reason: String) -> SceneError {
    SceneError::Syntax {
        path: path.to_path_buf(),
        line,
        reason,
    }
}
