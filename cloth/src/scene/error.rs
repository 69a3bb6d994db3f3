use std::path::PathBuf;

use crate::camera::CameraError;
use crate::math::Real;
use crate::model::FabricParam;
use crate::tracks::TracksError;

/// Why a scene directory, one of its files, or an exported file was rejected.
///
/// Every variant names the file it is about, and where it applies the field (a path such as
/// `camera[1].K` or `cloth.resolution`), the camera or the frame, so a user can fix the input
/// without reading code.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// A file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file or directory could not be written.
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// TOML syntax, an unknown field, a missing field or a wrong type. `message` is the parser's
    /// (it names the offending key or variant); `field` is the table path of the reported
    /// position, best effort (empty when the parser gave no position).
    #[error("{}{}: {}{message}", file.display(), location(*line, *column), field_prefix(field))]
    Parse {
        file: PathBuf,
        /// 1-based line, 0 when unknown.
        line: usize,
        /// 1-based column, 0 when unknown.
        column: usize,
        field: String,
        message: String,
    },
    /// A required field is absent (one that serde cannot require because another field may
    /// stand in for it, e.g. `K` versus a future `calib`).
    #[error("{}: {field} is missing", file.display())]
    MissingField { file: PathBuf, field: String },
    /// Two fields that exclude each other are both present.
    #[error("{}: {field} cannot be combined with {other}", file.display())]
    Conflict {
        file: PathBuf,
        field: String,
        other: String,
    },
    /// A scalar or vector outside its allowed range.
    #[error("{}: {field} = {value}: {reason}", file.display())]
    InvalidValue {
        file: PathBuf,
        field: String,
        value: String,
        reason: &'static str,
    },
    /// A `[fabric]` value that `Fabric::validate` rejects.
    #[error("{}: fabric.{} = {value}: {reason}", file.display(), param.name())]
    InvalidFabric {
        file: PathBuf,
        param: FabricParam,
        value: Real,
        reason: &'static str,
    },
    /// `[fit.bounds]` names no fabric parameter.
    #[error(
        "{}: fit.bounds.{name}: unknown fabric parameter (expected one of {})",
        file.display(),
        known_params()
    )]
    UnknownParameter { file: PathBuf, name: String },
    /// Bounds that give no searchable interval.
    #[error(
        "{}: fit.bounds.{} = {{ min = {min}, max = {max}, log = {log} }}: {reason}",
        file.display(),
        param.name()
    )]
    InvalidBounds {
        file: PathBuf,
        param: FabricParam,
        min: Real,
        max: Real,
        log: bool,
        reason: &'static str,
    },
    /// A driven particle outside the `nu × nv` grid.
    #[error(
        "{}: driven[{index}].particle = [{}, {}] is off the {nu}×{nv} grid",
        file.display(),
        particle.0,
        particle.1
    )]
    DrivenOffGrid {
        file: PathBuf,
        index: usize,
        particle: (usize, usize),
        nu: usize,
        nv: usize,
    },
    /// The same particle is driven twice.
    #[error(
        "{}: driven[{index}].particle = [{}, {}] is already driven by driven[{first}]",
        file.display(),
        particle.0,
        particle.1
    )]
    DuplicateDriven {
        file: PathBuf,
        index: usize,
        first: usize,
        particle: (usize, usize),
    },
    /// No `[[camera]]` at all.
    #[error("{}: camera: the scene has no cameras", file.display())]
    NoCameras { file: PathBuf },
    /// No camera with `use = "fit"`: nothing to fit against.
    #[error("{}: camera: no camera has use = \"fit\"", file.display())]
    NoFitCamera { file: PathBuf },
    /// Two cameras share a name (names are directory names under `masks/`).
    #[error("{}: camera[{index}].name = {name:?} is already used by camera[{first}]", file.display())]
    DuplicateCamera {
        file: PathBuf,
        index: usize,
        first: usize,
        name: String,
    },
    /// Camera parameters that `Camera::new` rejects.
    #[error("{}: {field} (camera {name:?}): {source}", file.display())]
    InvalidCamera {
        file: PathBuf,
        /// Path of the offending field, e.g. `camera[1].K`.
        field: String,
        name: String,
        #[source]
        source: CameraError,
    },
    /// `calib = "…"` (an OpenCV calibration file) reached the core unresolved: the `clothfit`
    /// command reads such files with OpenCV and puts their values inline first.
    #[error(
        "{}: camera[{index}].calib = {calib:?} (camera {name:?}): calibration files are read by the clothfit command, which puts them inline; here give K, dist, R and t inline",
        file.display()
    )]
    CalibNotSupported {
        file: PathBuf,
        index: usize,
        name: String,
        calib: String,
    },
    /// A corner of the initial flat cloth is at or behind a camera's image plane.
    #[error(
        "{}: camera[{index}] (camera {name:?}): cloth corner ({}, {}) lies behind the camera (z_cam = {z_cam})",
        file.display(),
        corner.0,
        corner.1
    )]
    ClothBehindCamera {
        file: PathBuf,
        index: usize,
        name: String,
        corner: (usize, usize),
        z_cam: Real,
    },
    /// A mask the scene needs does not exist.
    #[error("{}: missing mask for camera {camera:?}, frame {frame}", path.display())]
    MissingMask {
        camera: String,
        frame: u32,
        path: PathBuf,
    },
    /// A mask file that is not a decodable image.
    #[error("{}: mask for camera {camera:?}, frame {frame} does not decode: {source}", path.display())]
    MaskDecode {
        camera: String,
        frame: u32,
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    /// A mask whose size differs from the camera's `image_size`.
    #[error(
        "{}: mask for camera {camera:?}, frame {frame} is {}×{}, expected {}×{} (image_size)",
        path.display(),
        found.0,
        found.1,
        expected.0,
        expected.1
    )]
    MaskSize {
        camera: String,
        frame: u32,
        path: PathBuf,
        expected: (u32, u32),
        found: (u32, u32),
    },
    /// Frame 0 of a camera shows no cloth, so it cannot anchor a fit.
    #[error("{}: mask for camera {camera:?}, frame 0 has no cloth pixels", path.display())]
    EmptyFirstMask { camera: String, path: PathBuf },
    /// A file that is not a decodable image.
    #[error("{}: does not decode: {source}", path.display())]
    Decode {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    /// An image could not be encoded or written.
    #[error("{}: cannot write image: {source}", path.display())]
    Encode {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    /// A malformed line in a CSV or OBJ file.
    #[error("{}:{line}: {reason}", path.display())]
    Syntax {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    /// A per-frame table (trajectory, truth) that lacks a frame the scene uses.
    #[error("{}: frame {frame} is missing", path.display())]
    MissingFrame { path: PathBuf, frame: u32 },
    /// A truth table with a frame that lacks one driven point's row.
    #[error("{}: frame {frame} has no row for driven point {index}", path.display())]
    MissingSample {
        path: PathBuf,
        frame: u32,
        index: usize,
    },
    /// A value in a per-frame table that is NaN or infinite.
    #[error("{}:{line}: frame {frame}: value is not finite", path.display())]
    NonFiniteSample {
        path: PathBuf,
        line: usize,
        frame: u32,
    },
    /// A tracks file that is not valid JSON of the tracks format, or holds a bad value (the
    /// error names the file and, where it can, the observation and field).
    #[error(transparent)]
    Tracks(#[from] TracksError),
    /// Data handed to a writer that cannot form a valid file (e.g. a triangle index past the
    /// vertex list).
    #[error("{}: {reason}", path.display())]
    InvalidData { path: PathBuf, reason: String },
}

fn location(line: usize, column: usize) -> String {
    if line == 0 {
        String::new()
    } else {
        format!(":{line}:{column}")
    }
}

fn field_prefix(field: &str) -> String {
    if field.is_empty() {
        String::new()
    } else {
        format!("{field}: ")
    }
}

fn known_params() -> String {
    FabricParam::ALL.map(FabricParam::name).join(", ")
}
