//! Camera calibrations in OpenCV's FileStorage format (`.yml`, `.yaml`, `.xml`, `.json`), as
//! `cv::calibrateCamera` users save them.

use std::path::Path;

use clothfit_cloth::math::{Mat3, Real, Vec3};
use opencv::core::{
    self, FileNodeTraitConst, FileStorage, FileStorageTraitConst, Mat, MatTraitConst,
};
use opencv::prelude::*;

use crate::error::{CvContext, TrackingError};

/// One camera's intrinsics and pose, as read from a calibration file.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// `camera_matrix`.
    pub k: Mat3,
    /// `distortion_coefficients` (`k1 k2 p1 p2 k3`; missing trailing terms are 0).
    pub dist: [Real; 5],
    /// World → camera rotation: `R`, or `rvec` as a Rodrigues vector.
    pub r: Mat3,
    /// `t` or `tvec`: `x_cam = R·x_world + t`.
    pub t: Vec3,
    /// `image_width`, `image_height` when the file has them.
    pub image_size: Option<[u32; 2]>,
}

/// Reads a calibration: `camera_matrix` (3×3), `distortion_coefficients` (4, 5 or more values;
/// only the first 5 are used, and the rest must be 0), `R` (3×3) or `rvec` (3), `t` or `tvec`
/// (3), and optionally `image_width` and `image_height`.
pub fn read_calibration(path: &Path) -> Result<Calibration, TrackingError> {
    let bad = |field: &'static str, reason: String| TrackingError::Calibration {
        path: path.to_owned(),
        field,
        reason,
    };
    let name = path
        .to_str()
        .ok_or_else(|| bad("path", "is not UTF-8".into()))?;
    if !path.is_file() {
        return Err(bad("path", "no such file".into()));
    }
    let unreadable = |detail: String| {
        bad(
            "path",
            format!("OpenCV cannot read it as FileStorage{detail}"),
        )
    };
    let fs = FileStorage::new(name, core::FileStorage_Mode::READ as i32, "")
        .map_err(|e| unreadable(format!(": {}", e.message)))?;
    if !fs.is_opened().unwrap_or(false) {
        return Err(unreadable(String::new()));
    }
    let values = |field: &'static str| -> Result<Option<Vec<Real>>, TrackingError> {
        let node = fs
            .get(field)
            .context(|| format!("{}: {field}", path.display()))?;
        if node.empty().unwrap_or(true) || node.is_none().unwrap_or(true) {
            return Ok(None);
        }
        let mat = node
            .mat()
            .map_err(|e| bad(field, format!("is not a matrix: {e}")))?;
        mat_values(&mat)
            .map(Some)
            .map_err(|reason| bad(field, reason))
    };
    let exactly = |field: &'static str, v: Vec<Real>, n: usize| {
        if v.len() == n {
            Ok(v)
        } else {
            Err(bad(field, format!("has {} values, expected {n}", v.len())))
        }
    };
    let k = values("camera_matrix")?.ok_or_else(|| bad("camera_matrix", "missing".into()))?;
    let k = Mat3::from_row_slice(&exactly("camera_matrix", k, 9)?);
    let dist_values = values("distortion_coefficients")?.unwrap_or_default();
    if dist_values.len() > 5 && dist_values[5..].iter().any(|&c| c != 0.0) {
        return Err(bad(
            "distortion_coefficients",
            "only k1 k2 p1 p2 k3 are supported; the rational and thin-prism terms must be 0".into(),
        ));
    }
    let mut dist = [0.0; 5];
    for (d, v) in dist.iter_mut().zip(&dist_values) {
        *d = *v;
    }
    let r = match (values("R")?, values("rvec")?) {
        (Some(r), _) => Mat3::from_row_slice(&exactly("R", r, 9)?),
        (None, Some(rvec)) => rodrigues(&exactly("rvec", rvec, 3)?).map_err(|e| bad("rvec", e))?,
        (None, None) => return Err(bad("R", "missing (give R or rvec)".into())),
    };
    let t = match (values("t")?, values("tvec")?) {
        (Some(t), _) => exactly("t", t, 3)?,
        (None, Some(t)) => exactly("tvec", t, 3)?,
        (None, None) => return Err(bad("t", "missing (give t or tvec)".into())),
    };
    let int = |field: &'static str| -> Result<Option<u32>, TrackingError> {
        let node = fs
            .get(field)
            .context(|| format!("{}: {field}", path.display()))?;
        if node.empty().unwrap_or(true) || node.is_none().unwrap_or(true) {
            return Ok(None);
        }
        let v = node.real().map_err(|e| bad(field, e.to_string()))?;
        if v >= 1.0 && v.fract() == 0.0 && v <= u32::MAX as Real {
            Ok(Some(v as u32))
        } else {
            Err(bad(field, format!("{v} is not a positive whole number")))
        }
    };
    let image_size = match (int("image_width")?, int("image_height")?) {
        (Some(w), Some(h)) => Some([w, h]),
        _ => None,
    };
    Ok(Calibration {
        k,
        dist,
        r,
        t: Vec3::new(t[0], t[1], t[2]),
        image_size,
    })
}

/// Writes `calibration` in the layout [`read_calibration`] reads (with `R` as a matrix).
pub fn write_calibration(path: &Path, calibration: &Calibration) -> Result<(), TrackingError> {
    let name = path.to_str().ok_or_else(|| TrackingError::Calibration {
        path: path.to_owned(),
        field: "path",
        reason: "is not UTF-8".into(),
    })?;
    let ctx = || format!("{}: writing calibration", path.display());
    let mut fs = FileStorage::new(name, core::FileStorage_Mode::WRITE as i32, "").context(ctx)?;
    let mat = |rows: i32, values: &[Real]| {
        Mat::new_rows_cols_with_data(rows, values.len() as i32 / rows, values)
            .and_then(|m| m.try_clone())
    };
    let k: Vec<Real> = calibration.k.transpose().iter().copied().collect();
    let r: Vec<Real> = calibration.r.transpose().iter().copied().collect();
    if let Some([w, h]) = calibration.image_size {
        core::write_i32(&mut fs, "image_width", w as i32).context(ctx)?;
        core::write_i32(&mut fs, "image_height", h as i32).context(ctx)?;
    }
    core::write_mat(&mut fs, "camera_matrix", &mat(3, &k).context(ctx)?).context(ctx)?;
    core::write_mat(
        &mut fs,
        "distortion_coefficients",
        &mat(5, &calibration.dist).context(ctx)?,
    )
    .context(ctx)?;
    core::write_mat(&mut fs, "R", &mat(3, &r).context(ctx)?).context(ctx)?;
    core::write_mat(
        &mut fs,
        "t",
        &mat(3, calibration.t.as_slice()).context(ctx)?,
    )
    .context(ctx)?;
    fs.release().context(ctx)
}

/// Every element of a single-channel matrix, row by row, as f64.
fn mat_values(mat: &Mat) -> Result<Vec<Real>, String> {
    if mat.channels() != 1 {
        return Err(format!("has {} channels, expected 1", mat.channels()));
    }
    let mut as_f64 = Mat::default();
    mat.convert_to(&mut as_f64, core::CV_64F, 1.0, 0.0)
        .map_err(|e| e.to_string())?;
    let values: Vec<Real> = as_f64
        .data_typed::<f64>()
        .map(<[f64]>::to_vec)
        .map_err(|e| e.to_string())?;
    if let Some(v) = values.iter().find(|v| !v.is_finite()) {
        return Err(format!("holds {v}, not a finite number"));
    }
    Ok(values)
}

/// The rotation of a Rodrigues vector, through `cv::Rodrigues`.
fn rodrigues(rvec: &[Real]) -> Result<Mat3, String> {
    let src = Mat::from_slice(rvec).map_err(|e| e.to_string())?;
    let mut dst = Mat::default();
    opencv::calib3d::rodrigues(&src, &mut dst, &mut core::no_array()).map_err(|e| e.to_string())?;
    Ok(Mat3::from_row_slice(&mat_values(&dst)?))
}
