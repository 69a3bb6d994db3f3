//! What the fit cameras recorded, loaded on demand and kept: grey frames, silhouettes as
//! detection masks, and SIFT features, so that several trackers share one detection pass.

use std::collections::HashMap;
use std::path::Path;

use clothfit_cloth::camera::Camera;
use clothfit_cloth::scene::{CameraUse, SceneData};
use opencv::core::{Mat, Point, Size};
use opencv::imgproc;

use crate::error::{CvContext, TrackingError};
use crate::features::{Detector, Features};
use crate::image_io::mask_to_mat;
use crate::rays::{pixel_rays, Ray};
use crate::recording::Recording;

/// One fit camera's recording.
pub struct CameraFootage {
    pub name: String,
    pub camera: Camera,
    recording: Recording,
    /// Where to look for features: the observed silhouette, eroded so that keypoints whose
    /// patch straddles the background (which does not move with the cloth) are left out.
    masks: Vec<Mat>,
}

/// Every fit camera of a scene, frames `0..frames`.
pub struct Footage {
    pub cameras: Vec<CameraFootage>,
    pub frames: u32,
    detector: Detector,
    grey: HashMap<(usize, u32), Mat>,
    features: HashMap<(usize, u32), Features>,
}

impl Footage {
    /// The fit cameras of `data`, whose colour frames are under `dir/images/`. Validation
    /// cameras are left out: they stay unseen by everything the fit uses.
    pub fn new(dir: &Path, data: &SceneData, max_features: i32) -> Result<Footage, TrackingError> {
        let scene = &data.scene;
        let kernel = imgproc::get_structuring_element(
            imgproc::MORPH_ELLIPSE,
            Size::new(7, 7),
            Point::new(-1, -1),
        )
        .context(|| "building the erosion kernel".into())?;
        let mut cameras = Vec::new();
        for (c, sc) in scene.cameras.iter().enumerate() {
            if sc.usage != CameraUse::Fit {
                continue;
            }
            let masks = data.masks[c]
                .iter()
                .map(|m| {
                    let mut eroded = Mat::default();
                    imgproc::erode(
                        &mask_to_mat(m)?,
                        &mut eroded,
                        &kernel,
                        Point::new(-1, -1),
                        1,
                        opencv::core::BORDER_CONSTANT,
                        imgproc::morphology_default_border_value()
                            .context(|| "erosion border".into())?,
                    )
                    .context(|| format!("eroding {}'s silhouette", sc.name))?;
                    Ok(eroded)
                })
                .collect::<Result<Vec<_>, TrackingError>>()?;
            cameras.push(CameraFootage {
                name: sc.name.clone(),
                camera: sc.camera.clone(),
                recording: Recording::open(dir, &sc.name, scene.frames)?,
                masks,
            });
        }
        Ok(Footage {
            cameras,
            frames: scene.frames,
            detector: Detector::new(max_features)?,
            grey: HashMap::new(),
            features: HashMap::new(),
        })
    }

    /// Frame `frame` of camera `camera` in grey.
    pub fn grey(&mut self, camera: usize, frame: u32) -> Result<&Mat, TrackingError> {
        if !self.grey.contains_key(&(camera, frame)) {
            let image = self.cameras[camera].recording.grey(frame)?;
            self.grey.insert((camera, frame), image);
        }
        Ok(&self.grey[&(camera, frame)])
    }

    /// The SIFT features of frame `frame` of camera `camera`, inside the silhouette.
    pub fn features(&mut self, camera: usize, frame: u32) -> Result<&Features, TrackingError> {
        if !self.features.contains_key(&(camera, frame)) {
            let grey = self.grey(camera, frame)?.clone();
            let mask = &self.cameras[camera].masks[frame as usize];
            let found = self.detector.detect(&grey, mask)?;
            self.features.insert((camera, frame), found);
        }
        Ok(&self.features[&(camera, frame)])
    }

    /// Camera `camera`'s rays through `pixels`.
    pub fn rays(&self, camera: usize, pixels: &[[f32; 2]]) -> Result<Vec<Ray>, TrackingError> {
        pixel_rays(&self.cameras[camera].camera, pixels)
    }
}
