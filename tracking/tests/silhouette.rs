//! Silhouettes extracted from the synthetic colour frames match the true masks.

use clothfit_cloth::io::write_colour_png;
use clothfit_cloth::raster::{MaskScore, PixelBox, TexturedParams, TexturedRenderer};
use clothfit_tracking::{extract_silhouette, read_colour, ColourKey};

mod common;

fn worst_iou(background_noise: u8) -> f64 {
    let common::Clip {
        data,
        positions: frames,
        uvs,
        triangles,
    } = common::lift_corner_clip(12, 60);
    let scene = &data.scene;
    let mut renderer = TexturedRenderer::new(TexturedParams {
        background_noise,
        ..TexturedParams::default()
    });
    let dir = tempfile::tempdir().unwrap();
    let mut worst = f64::INFINITY;
    for (c, camera) in scene.cameras.iter().enumerate() {
        for frame in [0, 20, 35, 59] {
            let image = renderer.render(&camera.camera, &frames[frame], &uvs, &triangles);
            let path = dir.path().join(format!("{}-{frame}.png", camera.name));
            write_colour_png(&path, image).unwrap();
            let extracted =
                extract_silhouette(&read_colour(&path).unwrap(), &ColourKey::default()).unwrap();
            let truth = data.mask(c, frame as u32);
            let all = PixelBox::full(truth.width(), truth.height());
            let iou = MaskScore::within(&extracted, truth, &all).unwrap().iou();
            assert!(iou >= 0.98, "{} frame {frame}: IoU {iou:.4}", camera.name);
            worst = worst.min(iou);
        }
    }
    worst
}

#[test]
fn colour_key_silhouettes_match_the_true_masks() {
    let plain = worst_iou(0);
    let noisy = worst_iou(8);
    eprintln!("worst IoU: plain background {plain:.4}, noisy background {noisy:.4}");
}
