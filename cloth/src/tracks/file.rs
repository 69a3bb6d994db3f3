use std::path::{Path, PathBuf};

use super::{Anchor, Observation, Target, Tracks};

/// Why a tracks file could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TracksError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("{}: frames[{frame}][{index}].{field}: {reason}", path.display())]
    Invalid {
        path: PathBuf,
        frame: usize,
        index: usize,
        field: &'static str,
        reason: &'static str,
    },
}

/// Reads and checks a tracks file (JSON): every coordinate finite, every ray direction
/// non-zero.
pub fn read_tracks(path: &Path) -> Result<Tracks, TracksError> {
    let bytes = std::fs::read(path).map_err(|source| TracksError::Io {
        path: path.to_owned(),
        source,
    })?;
    parse_tracks(&bytes, path)
}

/// Parses and checks the contents of a tracks file, as [`read_tracks`] does; `path` only names
/// it in errors (the bytes may have come from anywhere, e.g. a scene sent over the network).
pub fn parse_tracks(bytes: &[u8], path: &Path) -> Result<Tracks, TracksError> {
    let tracks: Tracks = serde_json::from_slice(bytes).map_err(|source| TracksError::Json {
        path: path.to_owned(),
        source,
    })?;
    check(&tracks).map_err(|(frame, index, field, reason)| TracksError::Invalid {
        path: path.to_owned(),
        frame,
        index,
        field,
        reason,
    })?;
    Ok(tracks)
}

/// Writes `tracks` as JSON.
pub fn write_tracks(path: &Path, tracks: &Tracks) -> Result<(), TracksError> {
    let io = |source| TracksError::Io {
        path: path.to_owned(),
        source,
    };
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let text = serde_json::to_string(tracks).map_err(|source| TracksError::Json {
        path: path.to_owned(),
        source,
    })?;
    std::fs::write(path, text).map_err(io)
}

type Fault = (usize, usize, &'static str, &'static str);

fn check(tracks: &Tracks) -> Result<(), Fault> {
    for (frame, observations) in tracks.frames.iter().enumerate() {
        for (index, o) in observations.iter().enumerate() {
            check_observation(o).map_err(|(field, reason)| (frame, index, field, reason))?;
        }
    }
    Ok(())
}

fn check_observation(o: &Observation) -> Result<(), (&'static str, &'static str)> {
    let finite = |v: &[f64]| v.iter().all(|c| c.is_finite());
    let direction = |d: &[f64; 3]| d.iter().map(|c| c * c).sum::<f64>() > f64::MIN_POSITIVE;
    match &o.anchor {
        Anchor::Rest { x, z } if !finite(&[*x, *z]) => {
            return Err(("anchor.rest", "coordinates must be finite"))
        }
        Anchor::PreviousRay {
            origin,
            direction: d,
        } if !(finite(origin) && finite(d)) => {
            return Err(("anchor.previous_ray", "coordinates must be finite"))
        }
        Anchor::PreviousRay { direction: d, .. } if !direction(d) => {
            return Err(("anchor.previous_ray.direction", "must not be zero"))
        }
        _ => {}
    }
    match &o.target {
        Target::Point { position } if !finite(position) => {
            Err(("target.point.position", "coordinates must be finite"))
        }
        Target::Ray {
            origin,
            direction: d,
        } if !(finite(origin) && finite(d)) => Err(("target.ray", "coordinates must be finite")),
        Target::Ray { direction: d, .. } if !direction(d) => {
            Err(("target.ray.direction", "must not be zero"))
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray_observation(direction: [f64; 3]) -> Observation {
        Observation {
            feature: Some(3),
            anchor: Anchor::Rest { x: 0.2, z: 0.4 },
            target: Target::Ray {
                origin: [0.0, 2.0, 3.0],
                direction,
            },
        }
    }

    #[test]
    fn tracks_round_trip_through_json() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tracks/reference.json");
        let tracks = Tracks {
            method: "reference".into(),
            frames: vec![vec![], vec![ray_observation([0.0, -1.0, -1.0])]],
        };
        write_tracks(&path, &tracks).unwrap();
        assert_eq!(read_tracks(&path).unwrap(), tracks);
    }

    #[test]
    fn a_zero_ray_direction_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.json");
        let tracks = Tracks {
            method: "2d".into(),
            frames: vec![vec![], vec![ray_observation([0.0; 3])]],
        };
        write_tracks(&path, &tracks).unwrap();
        let err = read_tracks(&path).unwrap_err().to_string();
        assert!(
            err.contains("t.json") && err.contains("frames[1][0].target.ray.direction"),
            "{err}"
        );
    }

    #[test]
    fn unknown_fields_are_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.json");
        std::fs::write(&path, r#"{"method":"x","frames":[],"colour":1}"#).unwrap();
        let err = read_tracks(&path).unwrap_err().to_string();
        assert!(err.contains("unknown field `colour`"), "{err}");
    }
}
