//! SIFT features and descriptor matching.

use opencv::core::{self, KeyPoint, Mat, Ptr, Vector};
use opencv::features2d::{BFMatcher, SIFT};
use opencv::prelude::*;

use crate::error::{CvContext, TrackingError};

/// SIFT keypoints of one frame of one camera, and their descriptors (one row each).
#[derive(Debug)]
pub struct Features {
    pub points: Vec<[f32; 2]>,
    pub descriptors: Mat,
}

impl Features {
    /// Number of keypoints.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True with no keypoints.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The descriptors of `rows`, stacked in that order.
    pub fn select(&self, rows: &[usize]) -> Result<Mat, TrackingError> {
        stack(rows.iter().map(|&r| (&self.descriptors, r)))
    }
}

/// Stacks descriptor rows `(matrix, row)` into one matrix.
pub fn stack<'a>(rows: impl Iterator<Item = (&'a Mat, usize)>) -> Result<Mat, TrackingError> {
    let ctx = || "stacking descriptors".to_string();
    let mut out = Mat::default();
    for (m, r) in rows {
        out.push_back(&m.row(r as i32).context(ctx)?).context(ctx)?;
    }
    Ok(out)
}

/// Detects SIFT features, restricted to `mask` (8-bit, non-zero where to look).
pub struct Detector {
    sift: Ptr<SIFT>,
}

impl Detector {
    /// A detector keeping at most `max_features` per frame (0: all).
    pub fn new(max_features: i32) -> Result<Detector, TrackingError> {
        let sift = SIFT::create(max_features, 3, 0.04, 10.0, 1.6)
            .context(|| "creating the SIFT detector".to_string())?;
        Ok(Detector { sift })
    }

    /// The features of grey frame `image` inside `mask`.
    pub fn detect(&mut self, image: &Mat, mask: &Mat) -> Result<Features, TrackingError> {
        let ctx = || "detecting SIFT features".to_string();
        let mut keypoints: Vector<KeyPoint> = Vector::new();
        let mut descriptors = Mat::default();
        self.sift
            .detect_and_compute(image, mask, &mut keypoints, &mut descriptors, false)
            .context(ctx)?;
        Ok(Features {
            points: keypoints.iter().map(|k| [k.pt().x, k.pt().y]).collect(),
            descriptors,
        })
    }
}

/// A match of query row `query` to train row `train` that passed Lowe's ratio test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Match {
    pub query: usize,
    pub train: usize,
    pub distance: f32,
}

/// Matches each query descriptor to its nearest train descriptor (L2), keeping those whose
/// nearest is closer than `ratio` times the second nearest: on a repetitive print the second
/// nearest is often the same dot one tile over, and such a match is ambiguous.
pub fn ratio_matches(query: &Mat, train: &Mat, ratio: f32) -> Result<Vec<Match>, TrackingError> {
    let owners: Vec<usize> = (0..train.rows().max(0) as usize).collect();
    owner_ratio_matches(query, train, &owners, ratio)
}

/// [`ratio_matches`] where several train rows may describe one thing (`owners[row]`, e.g. one
/// feature seen in several frames): the second nearest is the nearest of another owner, so a
/// feature's own look-alikes do not make its match ambiguous.
pub fn owner_ratio_matches(
    query: &Mat,
    train: &Mat,
    owners: &[usize],
    ratio: f32,
) -> Result<Vec<Match>, TrackingError> {
    if query.rows() == 0 || train.rows() < 2 {
        return Ok(Vec::new());
    }
    let ctx = || "matching descriptors".to_string();
    let matcher = BFMatcher::new(core::NORM_L2, false).context(ctx)?;
    let mut knn: Vector<Vector<core::DMatch>> = Vector::new();
    // Enough neighbours to get past a feature's own rows (a multi-reference tracker keeps
    // up to ~20 per feature).
    let k = train.rows().min(24);
    matcher
        .knn_train_match_def(query, train, &mut knn, k)
        .context(ctx)?;
    Ok(knn
        .iter()
        .filter_map(|neighbours| {
            let best = neighbours.get(0).ok()?;
            let owner = owners[best.train_idx as usize];
            let second = neighbours
                .iter()
                .find(|m| owners[m.train_idx as usize] != owner)?;
            (best.distance < ratio * second.distance).then_some(Match {
                query: best.query_idx as usize,
                train: best.train_idx as usize,
                distance: best.distance,
            })
        })
        .collect())
}
