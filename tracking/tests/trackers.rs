//! Every tracker on synthetic footage of a lifted corner: each finds features, the accurate
//! ones stay close to the truth, and the tracks are data a fit can use.

use std::path::Path;

use clothfit_cloth::io::{image_path, write_colour_png, write_obj};
use clothfit_cloth::raster::{TexturedParams, TexturedRenderer};
use clothfit_cloth::scene::SceneData;
use clothfit_cloth::tracks::{Anchor, Target};
use clothfit_tracking::{
    frame_quality, track, Footage, FrameQuality, Method, TrackerParams, TruthMeshes,
};

mod common;

/// A 12 × 12, 30-frame lift-corner scene written with colour frames and true meshes.
fn footage(dir: &Path) -> SceneData {
    let common::Clip {
        data,
        positions: frames,
        uvs,
        triangles,
    } = common::lift_corner_clip(12, 30);
    let scene = &data.scene;
    let mut renderer = TexturedRenderer::new(TexturedParams::default());
    for camera in &scene.cameras {
        for (f, positions) in frames.iter().enumerate() {
            let image = renderer.render(&camera.camera, positions, &uvs, &triangles);
            write_colour_png(&image_path(dir, &camera.name, f as u32), image).unwrap();
        }
    }
    for (f, positions) in frames.iter().enumerate() {
        let path = dir.join("truth/mesh").join(format!("{f:06}.obj"));
        write_obj(&path, positions, None, &triangles).unwrap();
    }
    data
}

/// Observations per frame and the medians (over frames) of the per-frame error and outlier
/// share.
fn summary(quality: &[FrameQuality]) -> (f64, f64, f64) {
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let per_frame =
        quality.iter().map(|q| q.observations).sum::<usize>() as f64 / (quality.len() - 1) as f64;
    let error = median(
        quality
            .iter()
            .filter_map(|q| q.reprojection_px.or(q.marker_mm))
            .collect(),
    );
    let outliers = median(quality.iter().filter_map(|q| q.outliers).collect());
    (per_frame, error, outliers)
}

#[test]
fn trackers_follow_the_print() {
    let dir = tempfile::tempdir().unwrap();
    let data = footage(dir.path());
    let mut footage = Footage::new(dir.path(), &data, 0).unwrap();
    assert_eq!(
        footage.cameras.len(),
        2,
        "only the fit cameras are tracked in"
    );
    let truth = TruthMeshes::read(dir.path(), data.scene.frames)
        .unwrap()
        .expect("truth written");
    let cameras: Vec<_> = footage.cameras.iter().map(|c| c.camera.clone()).collect();
    for method in Method::ALL {
        let run = track(&mut footage, method, &TrackerParams::default()).unwrap();
        assert_eq!(run.tracks.method, method.name());
        assert_eq!(run.tracks.frames.len(), 30);
        assert!(
            run.tracks.frames[0].is_empty(),
            "{method}: nothing to track at frame 0"
        );
        for o in run.tracks.frames.iter().flatten() {
            let uvless = matches!(o.anchor, Anchor::PreviousRay { .. });
            assert_eq!(
                uvless,
                matches!(method, Method::Uvless | Method::LkUvless),
                "{method}"
            );
            assert_eq!(
                matches!(o.target, Target::Point { .. }),
                method == Method::Markers
            );
        }
        let (per_frame, error, outliers) = summary(&frame_quality(&run, &cameras, Some(&truth)));
        eprintln!(
            "{method}: {per_frame:.0} per frame, median error {error:.2}, outliers {outliers:.2}"
        );
        // Bounds well outside what the trackers do, inside what a broken one would.
        // Matching against older frames mismatches look-alikes in the repeating print (the
        // seed's finding); consecutive frames and optical flow hardly do.
        let (min_per_frame, max_error, max_outliers) = match method {
            Method::Markers => (10.0, 5.0, 0.1),
            Method::Uvless | Method::LkUvless => (200.0, 0.5, 0.1),
            Method::Lk => (200.0, 1.0, 0.1),
            Method::FrameToFrame => (50.0, 3.0, 0.3),
            Method::Reference | Method::MultiReference => (50.0, 6.0, 0.6),
        };
        assert!(
            per_frame >= min_per_frame,
            "{method}: {per_frame} per frame"
        );
        assert!(error <= max_error, "{method}: median error {error}");
        assert!(outliers <= max_outliers, "{method}: {outliers} outliers");
    }
}
