//! Silhouettes extracted from the synthetic colour frames match the true masks.

use clothfit_cloth::io::write_colour_png;
use clothfit_cloth::raster::{
    BitMask, MaskScore, PixelBox, PrintMap, PrintRenderer, TexturedParams, TexturedRenderer,
    PRINT_MAP_SIZE,
};
use clothfit_tracking::{extract_print, extract_silhouette, read_colour, ColourKey};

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

#[test]
fn the_print_key_finds_the_dots_of_the_print_in_light_and_shade() {
    let common::Clip {
        data,
        positions: frames,
        uvs,
        triangles,
    } = common::lift_corner_clip(12, 60);
    let mut renderer = TexturedRenderer::new(TexturedParams::default());
    // Where the print is saturated, texel by texel, as the key should find it.
    let n = PRINT_MAP_SIZE;
    let texture = renderer.texture().clone();
    let map = PrintMap::new(BitMask::from_fn(n, n, |a, b| {
        let [r, g, b] = texture.colour(
            (f64::from(a) + 0.5) / f64::from(n),
            (f64::from(b) + 0.5) / f64::from(n),
        );
        let (high, low) = (r.max(g).max(b), r.min(g).min(b));
        high - low > 0.35 * high
    }));
    let mut prints = PrintRenderer::new();
    let dir = tempfile::tempdir().unwrap();
    for (c, camera) in data.scene.cameras.iter().enumerate() {
        // Frame 59 has the corner lifted and a side turned from the light.
        for frame in [0, 59] {
            let image = renderer.render(&camera.camera, &frames[frame], &uvs, &triangles);
            let path = dir.path().join(format!("{}-{frame}.png", camera.name));
            write_colour_png(&path, image).unwrap();
            let silhouette = data.mask(c, frame as u32);
            let found = extract_print(&read_colour(&path).unwrap(), silhouette, 0.35).unwrap();
            let (expected, _) =
                prints.render(&camera.camera, &frames[frame], &uvs, &triangles, &map);
            let all = PixelBox::full(silhouette.width(), silhouette.height());
            let score = MaskScore::within(&found, expected, &all).unwrap();
            assert!(
                score.iou() >= 0.8,
                "{} frame {frame}: print IoU {:.3}",
                camera.name,
                score.iou()
            );
            let inside = MaskScore::within(&found, silhouette, &all).unwrap();
            assert_eq!(
                inside.intersection,
                found.count_ones(),
                "print off the cloth"
            );
        }
    }
}
