//! Perfect tracks from a synthetic scene's truth: what a flawless 3-D marker tracker would see.

use std::path::Path;

use clothfit_cloth::io::read_obj;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::scene::SceneError;
use clothfit_cloth::tracks::{Anchor, Observation, Target, Tracks};

/// Barycentric weights of the marked point in its triangle: off-centre, so that markers do
/// not all sit on the triangles' centroids.
const WEIGHTS: [f64; 3] = [0.5, 0.3, 0.2];

/// Tracks of `markers` material points spread evenly over the triangles of the frame-0 truth
/// mesh (`truth/mesh/000000.obj`, flat on the ground): each anchored at rest where it lies at
/// frame 0, and seen at frames 1..frames at its true position (the same triangle and weights
/// on `truth/mesh/<frame>.obj`). Frame 0 has no observations.
pub fn truth_tracks(scene: &Path, frames: u32, markers: usize) -> Result<Tracks, SceneError> {
    let mesh = |frame: u32| read_obj(&scene.join(format!("truth/mesh/{frame:06}.obj")));
    let (rest, triangles) = mesh(0)?;
    let step = (triangles.len() / markers.max(1)).max(1);
    let marked: Vec<[u32; 3]> = triangles
        .iter()
        .step_by(step)
        .take(markers)
        .copied()
        .collect();
    let point = |positions: &[Vec3], t: &[u32; 3]| -> Vec3 {
        t.iter()
            .zip(WEIGHTS)
            .map(|(&i, w)| positions[i as usize] * w)
            .sum()
    };
    let mut tracks = Tracks {
        method: "truth".into(),
        frames: vec![Vec::new()],
    };
    for frame in 1..frames {
        let (positions, _) = mesh(frame)?;
        let observations = marked
            .iter()
            .enumerate()
            .map(|(feature, t)| {
                let at_rest = point(&rest, t);
                Observation {
                    feature: Some(feature as u32),
                    anchor: Anchor::Rest {
                        x: at_rest.x,
                        z: at_rest.z,
                    },
                    target: Target::Point {
                        position: point(&positions, t).into(),
                    },
                }
            })
            .collect();
        tracks.frames.push(observations);
    }
    Ok(tracks)
}
