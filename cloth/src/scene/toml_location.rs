//! Turns a TOML error's byte span into a line, a column and a field path like `camera[1].K`,
//! because serde's message names the key only for unknown or missing fields.

use std::collections::HashMap;
use std::path::Path;

use super::SceneError;

/// A [`SceneError::Parse`] for `err`, raised while reading `text` from `file`.
pub(crate) fn parse_error(text: &str, file: &Path, err: &toml::de::Error) -> SceneError {
    let (line, column, field) = match err.span() {
        Some(span) => locate(text, span.start),
        None => (0, 0, String::new()),
    };
    SceneError::Parse {
        file: file.to_path_buf(),
        line,
        column,
        field,
        message: err.message().trim_end().to_string(),
    }
}

/// 1-based line and column of byte `offset`, and the dotted path of the key there (best effort:
/// the last table header above, plus the key on that line if it has one).
fn locate(text: &str, offset: usize) -> (usize, usize, String) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line_no = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;

    let mut table = String::new();
    let mut array_counts: HashMap<String, usize> = HashMap::new();
    for header_line in text[..line_start].lines() {
        if let Some(path) = header(header_line, &mut array_counts) {
            table = path;
        }
    }
    let line_end = text[line_start..]
        .find('\n')
        .map_or(text.len(), |i| line_start + i);
    let line = &text[line_start..line_end];
    let mut scratch = array_counts.clone();
    let field = if let Some(path) = header(line, &mut scratch) {
        path
    } else {
        match key_of(line) {
            Some(key) if table.is_empty() => key,
            Some(key) => format!("{table}.{key}"),
            None => table,
        }
    };
    (line_no, column, field)
}

/// The path a `[table]` or `[[array]]` header line opens, counting array elements.
fn header(line: &str, array_counts: &mut HashMap<String, usize>) -> Option<String> {
    let line = strip_comment(line).trim();
    if let Some(name) = line.strip_prefix("[[").and_then(|l| l.strip_suffix("]]")) {
        let name = name.trim().to_string();
        let n = array_counts.entry(name.clone()).or_insert(0);
        let path = format!("{name}[{n}]");
        *n += 1;
        Some(path)
    } else {
        line.strip_prefix('[')
            .and_then(|l| l.strip_suffix(']'))
            .map(|name| name.trim().to_string())
    }
}

/// The key of a `key = value` line.
fn key_of(line: &str) -> Option<String> {
    let line = strip_comment(line);
    let (key, _) = line.split_once('=')?;
    let key = key.trim().trim_matches('"');
    (!key.is_empty()).then(|| key.to_string())
}

fn strip_comment(line: &str) -> &str {
    // Good enough for locating: a '#' inside a quoted value only shortens what we look at.
    line.split('#').next().unwrap_or(line)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locates_keys_in_arrays_of_tables() {
        let text = "[scene]\nfps = 1\n[[camera]]\nname = \"a\"\n[[camera]]\nK = 3\n";
        let offset = text.find("K = ").unwrap() + 4;
        let (line, column, field) = locate(text, offset);
        assert_eq!((line, column, field.as_str()), (6, 5, "camera[1].K"));
    }
}
