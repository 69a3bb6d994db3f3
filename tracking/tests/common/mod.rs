//! The synthetic clip the tracking tests look at.

use clothfit_cloth::math::{Real, Vec3};
use clothfit_cloth::scene::{InitialPose, SceneData};
use clothfit_cloth::synth::{lift_corner, LiftCornerParams};

/// A lift-corner clip of `resolution`² particles and `frames` frames: the scene with its true
/// masks, the true positions per frame, and the texture coordinates and triangles to render
/// them with.
pub struct Clip {
    pub data: SceneData,
    pub positions: Vec<Vec<Vec3>>,
    pub uvs: Vec<(Real, Real)>,
    pub triangles: Vec<[u32; 3]>,
}

pub fn lift_corner_clip(resolution: usize, frames: u32) -> Clip {
    let synth = lift_corner(&LiftCornerParams {
        resolution,
        frames,
        ..LiftCornerParams::default()
    })
    .unwrap();
    let InitialPose::Known(pose) = synth.scene.initial else {
        panic!("the preset knows its pose")
    };
    let (data, positions) = synth.render(&pose).unwrap();
    let grid = &data.scene.grid;
    let uvs = grid.uvs();
    let triangles = grid.triangles();
    Clip {
        data,
        positions,
        uvs,
        triangles,
    }
}
