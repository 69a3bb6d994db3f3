//! Silhouette cost per camera view: project + rasterise, XOR/IoU against an observation, and both;
//! the cost of one textured, shaded colour view of the same cloth (`textured_per_view`); and of
//! its print, rendered and scored against an observed print, alone and with the silhouette
//! scored too (`print_per_view`).
//!
//! A 20 × 20-particle, 1 m cloth, lifted and folded, seen by a distorted 640 × 480 camera from
//! about 2.5 m, so the silhouette covers a realistic part of the image.

use std::f64::consts::PI;
use std::hint::black_box;

use clothfit_cloth::camera::Camera;
use clothfit_cloth::math::{Mat3, Real, Vec3};
use clothfit_cloth::model::{ClothGrid, Pose};
use clothfit_cloth::raster::{
    BitMask, ObservedMask, PrintMap, PrintRenderer, SilhouetteRenderer, TexturedParams,
    TexturedRenderer, PRINT_MAP_SIZE,
};
use criterion::{criterion_group, criterion_main, Criterion};

/// Cloth positions with a lifted corner and a fold; `phase` shifts the shape slightly.
fn folded_cloth(grid: &ClothGrid, phase: Real) -> Vec<Vec3> {
    let mut positions = grid.flat_positions(&Pose {
        origin: [-0.5, 0.0, -0.5],
        yaw_deg: 10.0,
    });
    for (i, p) in positions.iter_mut().enumerate() {
        let (u, v) = grid.uv(i);
        let lift = 0.4 * (u * v).powi(2) + 0.12 * libm::sin(PI * (u + phase)).max(0.0) * (1.0 - v);
        p.y = lift + 0.05 * libm::sin(3.0 * PI * v + phase).abs();
        p.x += 0.06 * libm::sin(2.0 * PI * v + phase);
    }
    positions
}

/// The silhouette of `positions` as `cam` sees it, as an observation.
fn observed_silhouette(cam: &Camera, positions: &[Vec3], triangles: &[[u32; 3]]) -> ObservedMask {
    let mut renderer = SilhouetteRenderer::new();
    ObservedMask::new(renderer.render(cam, positions, triangles).0.clone())
}

fn camera() -> Camera {
    let k = Mat3::new(600.0, 0.0, 319.5, 0.0, 600.0, 239.5, 0.0, 0.0, 1.0);
    let dist = [-0.12, 0.03, 0.0005, -0.0003, 0.0];
    let eye = Vec3::new(0.8, 1.6, -1.8);
    Camera::look_at(
        k,
        dist,
        &eye,
        &Vec3::new(0.0, 0.1, 0.0),
        &Vec3::y(),
        640,
        480,
    )
    .expect("valid camera")
}

fn bench_raster(c: &mut Criterion) {
    let grid = ClothGrid::new(20, 20, 1.0, 1.0);
    let triangles = grid.triangles();
    let cam = camera();
    let simulated = folded_cloth(&grid, 0.0);
    let observed = observed_silhouette(&cam, &folded_cloth(&grid, 0.15), &triangles);
    let mut renderer = SilhouetteRenderer::new();
    let (mask, bbox) = renderer.render(&cam, &simulated, &triangles);
    let score = observed.score(mask, &bbox).expect("same size");
    let distance = (cam.centre() - Vec3::new(0.0, 0.1, 0.0)).norm();
    println!(
        "camera at {distance:.2} m; silhouette {} px in a {}×{} box ({:.1} % of the image); \
         observed {} px; xor {}, IoU {:.3}",
        mask.count_ones(),
        bbox.width(),
        bbox.height(),
        100.0 * mask.count_ones() as Real / (640.0 * 480.0),
        observed.area(),
        score.xor,
        score.iou()
    );
    assert!(mask.count_ones() > 20_000, "silhouette unexpectedly small");
    let expected_area = mask.count_ones();
    let expected_xor = score.xor;
    let expected_box = bbox;

    let mut group = c.benchmark_group("silhouette_per_view");
    group.bench_function("project_rasterise", |b| {
        b.iter(|| {
            let (mask, bbox) = renderer.render(&cam, black_box(&simulated), black_box(&triangles));
            black_box(bbox);
            // Cheap checks that the work happened: the same box, and its middle row is not empty.
            assert_eq!(bbox, expected_box);
            assert!(mask
                .row(bbox.y0 + bbox.height() / 2)
                .iter()
                .any(|&w| w != 0));
        })
    });
    let (mask, bbox) = renderer.render(&cam, &simulated, &triangles);
    let mask = mask.clone();
    group.bench_function("xor_iou", |b| {
        b.iter(|| {
            let s = observed
                .score(black_box(&mask), black_box(&bbox))
                .expect("same size");
            assert_eq!(s.xor, expected_xor);
            black_box(s.iou())
        })
    });
    group.bench_function("render_and_score", |b| {
        b.iter(|| {
            let (mask, bbox) = renderer.render(&cam, black_box(&simulated), black_box(&triangles));
            let s = observed.score(mask, &bbox).expect("same size");
            assert_eq!(s.xor, expected_xor);
            assert_eq!(s.intersection + (s.union - observed.area()), expected_area);
            black_box(s.normalised_xor(observed.area()))
        })
    });
    group.finish();
}

fn bench_textured(c: &mut Criterion) {
    let grid = ClothGrid::new(20, 20, 1.0, 1.0);
    let triangles = grid.triangles();
    let uvs = grid.uvs();
    let cam = camera();
    let positions = folded_cloth(&grid, 0.0);
    let mut renderer = TexturedRenderer::new(TexturedParams::default());
    renderer.render(&cam, &positions, &uvs, &triangles);
    let expected_box = renderer.bbox();
    let expected_area = renderer.coverage().count_ones();
    println!(
        "textured view: {expected_area} cloth px in a {}×{} box",
        expected_box.width(),
        expected_box.height()
    );
    assert!(expected_area > 20_000, "cloth unexpectedly small");
    let probe = (
        expected_box.x0 + expected_box.width() / 2,
        expected_box.y0 + expected_box.height() / 2,
    );
    let expected_probe = *renderer.image().get_pixel(probe.0, probe.1);

    let mut group = c.benchmark_group("textured_per_view");
    group.bench_function("render_640x480_20x20", |b| {
        b.iter(|| {
            let image = renderer.render(
                &cam,
                black_box(&positions),
                black_box(&uvs),
                black_box(&triangles),
            );
            // Cheap checks that the work happened: the same pixel in the middle of the cloth.
            assert_eq!(*image.get_pixel(probe.0, probe.1), expected_probe);
            assert_eq!(renderer.bbox(), expected_box);
        })
    });
    group.finish();
}

fn bench_print(c: &mut Criterion) {
    let grid = ClothGrid::new(20, 20, 1.0, 1.0);
    let triangles = grid.triangles();
    let uvs = grid.uvs();
    let cam = camera();
    let n = PRINT_MAP_SIZE;
    // Dots of about a fifth of the cloth, as the synthetic scenes' print has.
    let map = PrintMap::new(BitMask::from_fn(n, n, |a, b| (a % 16 < 7) && (b % 16 < 7)));
    let mut renderer = PrintRenderer::new();
    let observed = ObservedMask::new(
        renderer
            .render(&cam, &folded_cloth(&grid, 0.0), &uvs, &triangles, &map)
            .0
            .clone(),
    );
    let simulated = folded_cloth(&grid, 0.05);
    let (mask, bbox) = renderer.render(&cam, &simulated, &uvs, &triangles, &map);
    let expected = observed.score(mask, &bbox).expect("same size");
    println!(
        "print view: {} print px observed, XOR {} against the shifted fold",
        observed.area(),
        expected.xor
    );
    assert!(observed.area() > 5_000, "print unexpectedly small");

    // A trial that scores the print scores the silhouette too: read off the print's coverage,
    // or rendered again by the silhouette rasteriser, as until 2026-12-25.
    let observed_silhouette = observed_silhouette(&cam, &folded_cloth(&grid, 0.0), &triangles);
    let mut silhouettes = SilhouetteRenderer::new();
    let expected_silhouette = {
        let (mask, bbox) = silhouettes.render(&cam, &simulated, &triangles);
        observed_silhouette.score(mask, &bbox).expect("same size")
    };
    let mut scored = |b: &mut criterion::Bencher, silhouette: Silhouette| {
        b.iter(|| {
            let (mask, bbox) = renderer.render(
                &cam,
                black_box(&simulated),
                black_box(&uvs),
                black_box(&triangles),
                black_box(&map),
            );
            let print = observed.score(mask, &bbox).expect("same size");
            assert_eq!(print, expected);
            let silhouette = match silhouette {
                Silhouette::None => return black_box(print.normalised_xor(observed.area())),
                Silhouette::FromCoverage => observed_silhouette.score(renderer.coverage(), &bbox),
                Silhouette::RasterisedAgain => {
                    let (mask, bbox) = silhouettes.render(&cam, black_box(&simulated), &triangles);
                    observed_silhouette.score(mask, &bbox)
                }
            }
            .expect("same size");
            assert_eq!(silhouette, expected_silhouette);
            black_box(silhouette.normalised_xor(observed_silhouette.area()))
        })
    };
    let mut group = c.benchmark_group("print_per_view");
    group.bench_function("render_and_score_640x480_20x20", |b| {
        scored(b, Silhouette::None)
    });
    group.bench_function("with_silhouette_from_coverage", |b| {
        scored(b, Silhouette::FromCoverage)
    });
    group.bench_function("with_silhouette_rasterised_again", |b| {
        scored(b, Silhouette::RasterisedAgain)
    });
    group.finish();
}

/// What a print benchmark scores besides the print.
#[derive(Clone, Copy)]
enum Silhouette {
    None,
    FromCoverage,
    RasterisedAgain,
}

criterion_group!(benches, bench_raster, bench_textured, bench_print);
criterion_main!(benches);
