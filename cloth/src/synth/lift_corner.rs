use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::camera::{Camera, CameraError};
use crate::dynamics::{SimError, SimParams};
use crate::math::{Mat3, Real, Vec3};
use crate::model::{ClothGrid, Fabric, FabricParam, Pose};
use crate::pipeline::{render_masks, simulate_frames};
use crate::scene::{CameraUse, DrivenPoint, FreeParam, InitialPose, Scene, SceneCamera, SceneData};

/// Settings of the `lift-corner` preset. Plain data with defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct LiftCornerParams {
    /// Particles along each side of the square cloth. Default 20.
    pub resolution: usize,
    /// Frames at 25 fps. Default 100 (4 s).
    pub frames: u32,
    /// Perturbs the corner's path; the same seed always gives the same scene. Default 1.
    pub seed: u64,
    /// Image width and height in pixels. Default 640 × 480.
    pub image_size: (u32, u32),
    /// The fabric that generates the scene (the fit's target). Default: stretch 800,
    /// bend 0.02, the other parameters at their defaults.
    pub fabric: Fabric,
}

impl Default for LiftCornerParams {
    fn default() -> Self {
        LiftCornerParams {
            resolution: 20,
            frames: 100,
            seed: 1,
            image_size: (640, 480),
            fabric: Fabric {
                stretch: 800.0,
                bend: 0.02,
                ..Fabric::default()
            },
        }
    }
}

/// A synthetic scene: its description and the motion that generates it.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthScene {
    /// The scene as written to `scene.toml` (the free parameters' start values are the
    /// geometric means of their bounds, not the truth).
    pub scene: Scene,
    /// The fabric that generated it.
    pub fabric: Fabric,
    /// The true driven-point positions, `driven[frame][point]`.
    pub driven: Vec<Vec<Vec3>>,
}

impl SynthScene {
    /// Simulates the scene with its true fabric and motion, the cloth starting flat in `pose`,
    /// and renders every camera's masks: the scene's data as its directory would hold it, with
    /// the true cloth positions per frame.
    pub fn render(&self, pose: &Pose) -> Result<(SceneData, Vec<Vec<Vec3>>), SimError> {
        let positions = simulate_frames(&self.scene, &self.fabric, pose, &self.driven)?;
        let masks = render_masks(&self.scene, &positions);
        let trajectories = vec![None; self.scene.driven.len()];
        Ok((
            SceneData {
                scene: self.scene.clone(),
                masks,
                prints: None,
                trajectories,
                tracks: None,
            },
            positions,
        ))
    }
}

const FPS: Real = 25.0;
/// The cloth's side, m.
const SIZE: Real = 1.0;
/// Where the cameras look: above the cloth's centre.
const TARGET: Vec3 = Vec3::new(0.5, 0.25, 0.5);

/// A 1 m square cloth lying flat whose corner (0, 0) is lifted, swung to and fro and lowered
/// across the cloth, so that it hangs, swings and folds. Three cameras look at it: two for the
/// fit and one held out for validation, the latter with visible barrel distortion.
pub fn lift_corner(params: &LiftCornerParams) -> Result<SynthScene, CameraError> {
    let n = params.resolution.max(2);
    let grid = ClothGrid::new(n, n, SIZE, SIZE);
    let free = vec![
        FreeParam {
            param: FabricParam::Stretch,
            min: 50.0,
            max: 5000.0,
            log: true,
        },
        FreeParam {
            param: FabricParam::Bend,
            min: 0.001,
            max: 1.0,
            log: true,
        },
    ];
    let mut start_fabric = params.fabric;
    for f in &free {
        start_fabric.set(f.param, (f.min * f.max).sqrt());
    }
    let scene = Scene {
        name: "lift-corner".to_string(),
        fps: FPS,
        frames: params.frames.max(1),
        gravity: Vec3::new(0.0, -9.81, 0.0),
        grid,
        initial: InitialPose::Known(Pose::default()),
        fabric: start_fabric,
        free,
        driven: vec![DrivenPoint {
            particle: (0, 0),
            index: 0,
            trajectory: None,
        }],
        cameras: cameras(params.image_size)?,
        sim: SimParams::default(),
        tracking: None,
        silhouette_pull: None,
        print: None,
    };
    let path = CornerPath::new(params.seed);
    let last = (scene.frames.max(2) - 1) as Real;
    let driven = (0..scene.frames)
        .map(|f| vec![path.at(f as Real / last)])
        .collect();
    Ok(SynthScene {
        scene,
        fabric: params.fabric,
        driven,
    })
}

fn cameras((width, height): (u32, u32)) -> Result<Vec<SceneCamera>, CameraError> {
    let (w, h) = (width as Real, height as Real);
    let focal = 0.9 * w;
    let k = Mat3::new(focal, 0.0, w / 2.0, 0.0, focal, h / 2.0, 0.0, 0.0, 1.0);
    let barrel = [-0.22, 0.05, 0.001, -0.0005, 0.0];
    let views = [
        ("cam0", 30.0, [0.0; 5], CameraUse::Fit),
        ("cam1", 150.0, [0.0; 5], CameraUse::Fit),
        ("cam2", 265.0, barrel, CameraUse::Validate),
    ];
    views
        .into_iter()
        .map(|(name, azimuth_deg, dist, usage)| {
            let (s, c) = libm::sincos((azimuth_deg as Real).to_radians());
            let eye = TARGET + Vec3::new(1.7 * c, 1.2, 1.7 * s);
            let camera = Camera::look_at(k, dist, &eye, &TARGET, &Vec3::y(), width, height)?;
            Ok(SceneCamera {
                name: name.to_string(),
                camera,
                usage,
            })
        })
        .collect()
}

/// The corner's path: a C¹ cubic through timed waypoints (time as a fraction of the clip).
struct CornerPath {
    keys: Vec<(Real, Vec3)>,
}

impl CornerPath {
    fn new(seed: u64) -> CornerPath {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut jitter = |p: Vec3| {
            let d = Vec3::new(
                rng.gen_range(-0.05..0.05),
                rng.gen_range(-0.05..0.05),
                rng.gen_range(-0.05..0.05),
            );
            p + d
        };
        let rest = Vec3::zeros();
        let landing = jitter(Vec3::new(0.7, 0.0, 0.7));
        let keys = vec![
            (0.0, rest),
            (0.08, rest),
            // Lift, moving in along the diagonal so that the cloth hangs and folds.
            (0.35, jitter(Vec3::new(0.2, 0.75, 0.2))),
            // Swing out to one side, then across to the other.
            (0.5, jitter(Vec3::new(0.65, 0.7, 0.05))),
            (0.62, jitter(Vec3::new(0.1, 0.72, 0.6))),
            (0.75, jitter(Vec3::new(0.35, 0.55, 0.35))),
            // Lower it across the cloth and leave it there.
            (0.92, Vec3::new(landing.x, 0.0, landing.z)),
            (1.0, Vec3::new(landing.x, 0.0, landing.z)),
        ];
        CornerPath { keys }
    }

    /// Position at time fraction `s` in [0, 1]; never below the ground.
    fn at(&self, s: Real) -> Vec3 {
        let k = &self.keys;
        let s = s.clamp(0.0, 1.0);
        let i = k
            .iter()
            .rposition(|(t, _)| *t <= s)
            .unwrap_or(0)
            .min(k.len() - 2);
        let ((t0, p0), (t1, p1)) = (k[i], k[i + 1]);
        let tangent = |j: usize| -> Vec3 {
            // Zero at the ends and where the corner rests (so it starts and stops smoothly).
            if j == 0 || j + 1 == k.len() || k[j - 1].1 == k[j].1 || k[j + 1].1 == k[j].1 {
                Vec3::zeros()
            } else {
                (k[j + 1].1 - k[j - 1].1) / (k[j + 1].0 - k[j - 1].0)
            }
        };
        let dt = t1 - t0;
        let u = (s - t0) / dt;
        let (u2, u3) = (u * u, u * u * u);
        let p = p0 * (2.0 * u3 - 3.0 * u2 + 1.0)
            + tangent(i) * (dt * (u3 - 2.0 * u2 + u))
            + p1 * (-2.0 * u3 + 3.0 * u2)
            + tangent(i + 1) * (dt * (u3 - u2));
        Vec3::new(p.x, p.y.max(0.0), p.z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_corner_starts_at_rest_and_is_lifted_and_lowered() {
        let synth = lift_corner(&LiftCornerParams::default()).unwrap();
        let path: Vec<Vec3> = synth.driven.iter().map(|d| d[0]).collect();
        assert_eq!(path[0], Vec3::zeros());
        let top = path.iter().map(|p| p.y).fold(0.0, Real::max);
        assert!(top > 0.6, "corner lifted only {top} m");
        assert!(path.last().unwrap().y.abs() < 1e-12, "corner not lowered");
        assert!(path.iter().all(|p| p.y >= 0.0));
        // Per-frame moves stay moderate: the motion is smooth.
        let step = path
            .windows(2)
            .map(|w| (w[1] - w[0]).norm())
            .fold(0.0, Real::max);
        assert!(step < 0.1, "largest per-frame move {step} m");
    }

    #[test]
    fn seeds_change_the_path_and_repeat_exactly() {
        let p = |seed| {
            lift_corner(&LiftCornerParams {
                seed,
                ..Default::default()
            })
            .unwrap()
            .driven
        };
        assert_eq!(p(3), p(3));
        assert_ne!(p(3), p(4));
    }
}
