use std::path::PathBuf;

/// Why tracking, calibration loading or silhouette extraction failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrackingError {
    /// OpenCV refused an operation; `context` says which and on what.
    #[error("{context}: {source}")]
    OpenCv {
        context: String,
        source: opencv::Error,
    },
    #[error("{}: {reason}", path.display())]
    Image { path: PathBuf, reason: String },
    #[error("{}: {field}: {reason}", path.display())]
    Calibration {
        path: PathBuf,
        field: &'static str,
        reason: String,
    },
    /// A scene field that tracking-side loading (calibration files) refuses.
    #[error("{}: {field}: {reason}", path.display())]
    SceneField {
        path: PathBuf,
        field: String,
        reason: String,
    },
    #[error(transparent)]
    Scene(#[from] clothfit_cloth::scene::SceneError),
    #[error(transparent)]
    Tracks(#[from] clothfit_cloth::tracks::TracksError),
}

/// Attaches a context to OpenCV's errors.
pub(crate) trait CvContext<T> {
    fn context(self, context: impl FnOnce() -> String) -> Result<T, TrackingError>;
}

impl<T> CvContext<T> for opencv::Result<T> {
    fn context(self, context: impl FnOnce() -> String) -> Result<T, TrackingError> {
        self.map_err(|source| TrackingError::OpenCv {
            context: context(),
            source,
        })
    }
}

/// `path` as the string OpenCV takes, or an error naming it.
pub(crate) fn cv_path(path: &std::path::Path) -> Result<&str, TrackingError> {
    path.to_str().ok_or_else(|| TrackingError::Image {
        path: path.to_owned(),
        reason: "path is not UTF-8".into(),
    })
}
