//! Ray casts against the simulated cloth: hits where a ray meets the surface (the nearest
//! layer of a fold), misses beside it, agrees with testing every triangle, and gives an
//! attractor that pulls the hit point.

use clothfit_cloth::dynamics::{AttractionLaw, AttractorTarget, ClothState, SimParams, Simulator};
use clothfit_cloth::geometry::ray_triangle;
use clothfit_cloth::math::{Real, Vec3};
use clothfit_cloth::model::{ClothGrid, Fabric};

const GRAVITY: Vec3 = Vec3::new(0.0, -9.81, 0.0);

fn simulator(n: usize) -> Simulator {
    let grid = ClothGrid::new(n, n, 1.0, 1.0);
    Simulator::new(
        &grid,
        &Fabric::default(),
        &SimParams::default(),
        GRAVITY,
        &[],
    )
}

/// The flat cloth folded along v = 0.5: its v < 0.5 half laid over the other, 5 cm up.
fn folded(sim: &mut Simulator) {
    let x: Vec<Vec3> = sim
        .state()
        .positions
        .iter()
        .map(|p| {
            if p.z < 0.5 {
                Vec3::new(p.x, 0.05, 1.0 - p.z)
            } else {
                *p
            }
        })
        .collect();
    sim.set_state(&ClothState::at_rest(x));
}

#[test]
fn a_ray_hits_the_flat_cloth_where_it_points_and_misses_beside_it() {
    let sim = simulator(9);
    let x = &sim.state().positions;
    let origin = Vec3::new(0.31, 2.0, 0.77);
    let hit = sim
        .cast_ray(&origin, &Vec3::new(0.0, -3.0, 0.0))
        .expect("straight down onto the cloth");
    assert!(
        (hit.point - Vec3::new(0.31, 0.0, 0.77)).norm() < 1e-12,
        "{}",
        hit.point
    );
    assert!((hit.distance - 2.0).abs() < 1e-12);
    let p: Vec3 = (0..3)
        .map(|k| x[hit.triangle[k] as usize] * hit.weights[k])
        .sum();
    assert!((p - hit.point).norm() < 1e-12);
    assert!(hit.weights.iter().all(|&w| w >= -1e-12));
    assert_eq!(sim.grid().triangles()[hit.triangle_index], hit.triangle);

    assert!(sim
        .cast_ray(&Vec3::new(1.2, 1.0, 0.5), &-Vec3::y())
        .is_none());
    assert!(sim.cast_ray(&origin, &Vec3::y()).is_none(), "pointing away");
    assert!(
        sim.cast_ray(&origin, &Vec3::zeros()).is_none(),
        "no direction"
    );
}

#[test]
fn on_a_fold_the_nearest_layer_is_hit() {
    let mut sim = simulator(11);
    folded(&mut sim);
    let down = sim
        .cast_ray(&Vec3::new(0.43, 1.0, 0.71), &-Vec3::y())
        .expect("hits");
    assert!(
        (down.point.y - 0.05).abs() < 1e-12,
        "from above: {}",
        down.point
    );
    let up = sim
        .cast_ray(&Vec3::new(0.43, -1.0, 0.71), &Vec3::y())
        .expect("hits");
    assert!(up.point.y.abs() < 1e-12, "from below: {}", up.point);
}

#[test]
fn many_rays_agree_with_testing_every_triangle() {
    let mut sim = simulator(12);
    folded(&mut sim);
    let x = sim.state().positions.clone();
    let triangles = sim.grid().triangles();
    let eye = Vec3::new(1.7, 1.2, -0.4);
    let rays: Vec<(Vec3, Vec3)> = (0..400)
        .map(|k| {
            let (u, v) = ((k % 20) as Real / 19.0, (k / 20) as Real / 19.0);
            let aim = Vec3::new(-0.1 + 1.2 * u, 0.02, -0.1 + 1.2 * v);
            (eye, aim - eye)
        })
        .collect();
    let hits = sim.cast_rays(&rays);
    assert_eq!(hits.len(), rays.len());
    let mut hit_count = 0;
    for ((origin, dir), hit) in rays.iter().zip(&hits) {
        let d = dir.normalize();
        let brute = triangles
            .iter()
            .filter_map(|t| {
                let [a, b, c] = t.map(|i| &x[i as usize]);
                ray_triangle(origin, &d, a, b, c).map(|(s, _)| s)
            })
            .min_by(Real::total_cmp);
        match (hit, brute) {
            (None, None) => {}
            (Some(h), Some(t)) => {
                assert!((h.distance - t).abs() < 1e-12, "{} vs {t}", h.distance);
                assert_eq!(sim.cast_ray(origin, dir).as_ref(), Some(h));
                hit_count += 1;
            }
            (h, b) => panic!("cast {h:?}, every triangle {b:?}"),
        }
    }
    assert!(hit_count > 100, "only {hit_count} of 400 rays hit");
}

#[test]
fn an_attractor_at_the_hit_pulls_that_point() {
    let mut sim = simulator(10);
    let hit = sim
        .cast_ray(&Vec3::new(0.62, 1.0, 0.38), &-Vec3::y())
        .expect("hits");
    let target = hit.point + Vec3::new(0.0, 0.1, 0.0);
    let attractor = hit.attractor(AttractorTarget::Point(target), AttractionLaw::Linear, 50.0);
    assert!((attractor.surface_point(&sim.state().positions) - hit.point).norm() < 1e-12);
    sim.set_attractors(&[attractor]).expect("a valid attractor");
    let before = attractor.distance(&sim.state().positions);
    for _ in 0..10 {
        sim.advance_frame(0.04, &[]).expect("stable");
    }
    let after = attractor.distance(&sim.state().positions);
    assert!(after < 0.5 * before, "distance {before} -> {after}");
}
