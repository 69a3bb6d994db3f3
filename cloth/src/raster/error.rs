/// Why two silhouettes could not be compared.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RasterError {
    /// The masks cover images of different sizes, typically a camera whose `width × height`
    /// does not match its observed mask image.
    #[error("mask sizes differ: observed {observed:?}, simulated {simulated:?} (width, height)")]
    SizeMismatch {
        /// Observed mask `(width, height)`.
        observed: (u32, u32),
        /// Simulated mask `(width, height)`.
        simulated: (u32, u32),
    },
    /// A silhouette was scored at a frame or camera the observations do not have.
    #[error("camera {camera} has no observed silhouette at frame {frame}")]
    NoObservation {
        /// The camera's index in the scene.
        camera: usize,
        /// The frame asked for.
        frame: u32,
    },
}
