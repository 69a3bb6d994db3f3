//! One test per scene defect: the fixture with exactly one thing changed.

use std::path::Path;

use crate::camera::CameraError;
use crate::dynamics::{SelfCollisionParams, SimParams, Substeps};
use crate::math::Vec3;
use crate::model::{Fabric, FabricParam, Pose};

use super::*;

const FIXTURE: &str = include_str!("../../tests/fixtures/scene.toml");
const FILE: &str = "scenes/fixture/scene.toml";

fn parse(text: &str) -> Result<Scene, SceneError> {
    Scene::from_toml_str(text, Path::new(FILE))
}

/// The fixture with the single occurrence of `old` replaced by `new`.
fn edit(old: &str, new: &str) -> String {
    assert_eq!(
        FIXTURE.matches(old).count(),
        1,
        "fixture must contain {old:?} exactly once"
    );
    FIXTURE.replace(old, new)
}

/// Parses text that must fail; checks the message names the file and each of `names`.
fn rejected(text: &str, names: &[&str]) -> SceneError {
    let err = parse(text).expect_err("scene should be rejected");
    let msg = err.to_string();
    assert!(msg.contains(FILE), "message does not name the file: {msg}");
    for name in names {
        assert!(msg.contains(name), "message does not name {name:?}: {msg}");
    }
    err
}

fn assert_invalid_value(err: &SceneError, expected: &str) {
    match err {
        SceneError::InvalidValue { field, .. } => assert_eq!(field, expected),
        other => panic!("expected InvalidValue for {expected}, got {other:?}"),
    }
}

fn assert_parse_error(err: &SceneError, expected_field: &str) {
    match err {
        SceneError::Parse { field, line, .. } => {
            assert_eq!(field, expected_field);
            assert!(*line > 0, "no line reported");
        }
        other => panic!("expected Parse at {expected_field}, got {other:?}"),
    }
}

#[test]
fn the_fixture_is_valid() {
    let s = parse(FIXTURE).expect("fixture parses");
    assert_eq!(s.name, "fixture");
    assert_eq!(s.frames, 3);
    assert_eq!(s.gravity, Vec3::new(0.0, -9.81, 0.0));
    assert_eq!(
        (s.grid.nu, s.grid.nv, s.grid.width, s.grid.height),
        (5, 4, 1.0, 0.8)
    );
    assert_eq!(s.initial, InitialPose::Known(Pose::default()));
    // Omitted fabric fields take their defaults.
    assert_eq!(
        s.fabric,
        Fabric {
            density: 0.2,
            stretch: 500.0,
            bend: 0.05,
            ..Fabric::default()
        }
    );
    let free: Vec<_> = s.free.iter().map(|f| f.param).collect();
    assert_eq!(
        free,
        [FabricParam::Stretch, FabricParam::Bend],
        "canonical order"
    );
    assert_eq!(s.driven[1].particle, (4, 3));
    assert_eq!(s.driven[1].index, 3 * 5 + 4);
    assert_eq!(
        s.driven[1].trajectory.as_deref(),
        Some(Path::new("driven/1.csv"))
    );
    assert_eq!(s.cameras[0].usage, CameraUse::Fit);
    assert_eq!(s.cameras[1].usage, CameraUse::Validate);
    assert_eq!(
        s.sim,
        SimParams {
            substeps: Substeps::Fixed(2),
            cg_tolerance: 1e-6,
            ..SimParams::default()
        }
    );
}

#[test]
fn toml_syntax_error() {
    let err = rejected(&edit("fps = 25.0", "fps = = 25.0"), &["scene.fps"]);
    assert_parse_error(&err, "scene.fps");
}

#[test]
fn unknown_fabric_field_is_named() {
    let err = rejected(&edit("stretch = 500.0", "strech = 500.0"), &["strech"]);
    assert_parse_error(&err, "fabric.strech");
}

#[test]
fn unknown_table_is_named() {
    let err = rejected(
        &format!("{FIXTURE}\n[simulatoin]\nsubsteps = 2\n"),
        &["simulatoin"],
    );
    assert!(matches!(err, SceneError::Parse { .. }), "{err:?}");
}

#[test]
fn wrong_type_names_the_field() {
    let err = rejected(&edit("fps = 25.0", "fps = \"fast\""), &["scene.fps"]);
    assert_parse_error(&err, "scene.fps");
}

#[test]
fn fps_must_be_positive_and_finite() {
    for bad in ["0.0", "-25.0", "nan", "inf"] {
        let err = rejected(&edit("fps = 25.0", &format!("fps = {bad}")), &["scene.fps"]);
        assert_invalid_value(&err, "scene.fps");
    }
}

#[test]
fn zero_frames() {
    let err = rejected(&edit("frames = 3", "frames = 0"), &["scene.frames"]);
    assert_invalid_value(&err, "scene.frames");
}

#[test]
fn resolution_below_two() {
    for bad in ["[1, 4]", "[5, 0]"] {
        let text = edit("resolution = [5, 4]", &format!("resolution = {bad}"));
        let err = rejected(&text, &["cloth.resolution"]);
        assert_invalid_value(&err, "cloth.resolution");
    }
}

#[test]
fn size_must_be_positive_and_finite() {
    for bad in ["[0.0, 0.8]", "[1.0, -1.0]", "[inf, 0.8]", "[1.0, nan]"] {
        let err = rejected(
            &edit("size = [1.0, 0.8]", &format!("size = {bad}")),
            &["cloth.size"],
        );
        assert_invalid_value(&err, "cloth.size");
    }
}

#[test]
fn origin_must_be_on_the_ground_and_finite() {
    for bad in ["[0.0, 0.1, 0.0]", "[nan, 0.0, 0.0]"] {
        let text = edit("origin = [0.0, 0.0, 0.0]", &format!("origin = {bad}"));
        let err = rejected(&text, &["cloth.origin"]);
        assert_invalid_value(&err, "cloth.origin");
    }
}

#[test]
fn yaw_must_be_finite() {
    let err = rejected(&edit("yaw_deg = 0.0", "yaw_deg = inf"), &["cloth.yaw_deg"]);
    assert_invalid_value(&err, "cloth.yaw_deg");
}

#[test]
fn estimate_excludes_a_given_pose() {
    let text = edit("yaw_deg = 0.0", "initial = \"estimate\"");
    let err = rejected(&text, &["cloth.initial", "cloth.origin"]);
    assert!(matches!(err, SceneError::Conflict { .. }), "{err:?}");
}

#[test]
fn unknown_initial_mode() {
    let text = edit(
        "origin = [0.0, 0.0, 0.0]\nyaw_deg = 0.0",
        "initial = \"guess\"",
    );
    let err = rejected(&text, &["cloth.initial", "guess"]);
    assert_parse_error(&err, "cloth.initial");
}

#[test]
fn gravity_must_be_finite() {
    let text = edit("gravity = [0.0, -9.81, 0.0]", "gravity = [0.0, nan, 0.0]");
    let err = rejected(&text, &["scene.gravity"]);
    assert_invalid_value(&err, "scene.gravity");
}

#[test]
fn gravity_defaults_when_omitted() {
    let s = parse(&edit("gravity = [0.0, -9.81, 0.0]\n", "")).expect("valid");
    assert_eq!(s.gravity, Vec3::new(0.0, -9.81, 0.0));
}

#[test]
fn fabric_values_are_checked() {
    for (old, new, param) in [
        ("density = 0.2", "density = 0.0", FabricParam::Density),
        ("density = 0.2", "density = nan", FabricParam::Density),
        ("bend = 0.05", "bend = -0.05", FabricParam::Bend),
    ] {
        let err = rejected(&edit(old, new), &[&format!("fabric.{}", param.name())]);
        match err {
            SceneError::InvalidFabric { param: p, .. } => assert_eq!(p, param),
            other => panic!("expected InvalidFabric, got {other:?}"),
        }
    }
}

#[test]
fn bounds_min_must_be_below_max() {
    let text = edit("min = 0.001, max = 1.0", "min = 1.0, max = 1.0");
    let err = rejected(&text, &["fit.bounds.bend", "min must be < max"]);
    assert!(
        matches!(
            err,
            SceneError::InvalidBounds {
                param: FabricParam::Bend,
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn bounds_must_be_finite() {
    let text = edit("max = 5000.0", "max = inf");
    let err = rejected(&text, &["fit.bounds.stretch", "finite"]);
    assert!(
        matches!(
            err,
            SceneError::InvalidBounds {
                param: FabricParam::Stretch,
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn log_bounds_need_a_positive_min() {
    let text = edit("min = 0.001, max = 1.0", "min = 0.0, max = 1.0");
    let err = rejected(&text, &["fit.bounds.bend", "min > 0"]);
    assert!(
        matches!(
            err,
            SceneError::InvalidBounds {
                param: FabricParam::Bend,
                ..
            }
        ),
        "{err:?}"
    );
    // The same bounds are fine on a linear scale.
    parse(&edit(
        "min = 0.001, max = 1.0, log = true",
        "min = 0.0, max = 1.0",
    ))
    .expect("valid");
}

#[test]
fn unknown_bounded_parameter() {
    let text = edit("bend = { min", "bendd = { min");
    let err = rejected(&text, &["fit.bounds.bendd"]);
    assert!(
        matches!(err, SceneError::UnknownParameter { ref name, .. } if name == "bendd"),
        "{err:?}"
    );
}

#[test]
fn unknown_bounds_field() {
    let text = edit("max = 5000.0, log = true", "max = 5000.0, logg = true");
    let err = rejected(&text, &["logg", "fit.bounds.stretch"]);
    assert_parse_error(&err, "fit.bounds.stretch");
}

#[test]
fn a_bounded_parameter_may_also_have_a_fixed_value() {
    // `stretch` is both in [fabric] and [fit.bounds] in the fixture: the fixed value is kept as
    // a start point, and the parameter is free.
    let s = parse(FIXTURE).expect("valid");
    assert_eq!(s.fabric.stretch, 500.0);
    assert!(s.free.iter().any(|f| f.param == FabricParam::Stretch));
}

#[test]
fn driven_particle_off_the_grid() {
    let text = edit("particle = [4, 3]", "particle = [5, 3]");
    let err = rejected(&text, &["driven[1].particle", "5×4"]);
    assert!(
        matches!(
            err,
            SceneError::DrivenOffGrid {
                index: 1,
                particle: (5, 3),
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn duplicate_driven_particle() {
    let text = edit("particle = [4, 3]", "particle = [0, 0]");
    let err = rejected(&text, &["driven[1].particle", "driven[0]"]);
    assert!(
        matches!(
            err,
            SceneError::DuplicateDriven {
                index: 1,
                first: 0,
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn zero_driven_points_are_allowed() {
    let text = edit("[[driven]]\nparticle = [0, 0]\n\n", "");
    let text = text.replace(
        "[[driven]]\nparticle = [4, 3]\ntrajectory = \"driven/1.csv\"\n",
        "",
    );
    assert!(parse(&text).expect("valid").driven.is_empty());
}

/// The fixture without its cameras.
fn without_cameras() -> String {
    let at = FIXTURE.find("[[camera]]").expect("fixture has cameras");
    FIXTURE[..at].to_string()
}

#[test]
fn no_cameras() {
    let err = rejected(&without_cameras(), &["camera"]);
    assert!(matches!(err, SceneError::NoCameras { .. }), "{err:?}");
}

#[test]
fn duplicate_camera_names() {
    let err = rejected(
        &edit("name = \"side\"", "name = \"top\""),
        &["camera[1].name", "camera[0]"],
    );
    assert!(
        matches!(
            err,
            SceneError::DuplicateCamera {
                index: 1,
                first: 0,
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn camera_name_must_be_a_directory_name() {
    for bad in ["", "../up", "a/b"] {
        let err = rejected(
            &edit("name = \"side\"", &format!("name = {bad:?}")),
            &["camera[1].name"],
        );
        assert_invalid_value(&err, "camera[1].name");
    }
}

fn assert_camera_error(
    err: &SceneError,
    expected_field: &str,
    check: impl Fn(&CameraError) -> bool,
) {
    match err {
        SceneError::InvalidCamera { field, source, .. } => {
            assert_eq!(field, expected_field);
            assert!(check(source), "unexpected camera error {source:?}");
        }
        other => panic!("expected InvalidCamera, got {other:?}"),
    }
}

const SIDE_K: &str = "K = [[50.0, 0.0, 32.0], [0.0, 50.0, 24.0], [0.0, 0.0, 1.0]]\ndist = [0.01";

#[test]
fn non_finite_k() {
    let text = edit(
        SIDE_K,
        "K = [[nan, 0.0, 32.0], [0.0, 50.0, 24.0], [0.0, 0.0, 1.0]]\ndist = [0.01",
    );
    let err = rejected(&text, &["camera[1].K", "side"]);
    assert_camera_error(&err, "camera[1].K", |e| {
        matches!(e, CameraError::NonFinite { .. })
    });
}

#[test]
fn singular_k() {
    let text = edit(
        SIDE_K,
        "K = [[0.0, 0.0, 32.0], [0.0, 50.0, 24.0], [0.0, 0.0, 1.0]]\ndist = [0.01",
    );
    let err = rejected(&text, &["camera[1].K"]);
    assert_camera_error(&err, "camera[1].K", |e| matches!(e, CameraError::SingularK));
}

#[test]
fn r_not_a_rotation() {
    let text = edit(
        "R = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]",
        "R = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]",
    );
    let err = rejected(&text, &["camera[1].R"]);
    assert_camera_error(&err, "camera[1].R", |e| {
        matches!(e, CameraError::NotRotation { .. })
    });
}

#[test]
fn zero_image_size() {
    let text = FIXTURE.replacen("image_size = [64, 48]", "image_size = [0, 48]", 1);
    let err = rejected(&text, &["camera[0].image_size"]);
    assert_camera_error(&err, "camera[0].image_size", |e| {
        matches!(e, CameraError::ImageSize { .. })
    });
}

#[test]
fn dist_of_the_wrong_length() {
    let text = edit(
        "dist = [0.01, -0.02, 0.0, 0.0, 0.0]",
        "dist = [0.01, -0.02, 0.0, 0.0]",
    );
    let err = rejected(&text, &["camera[1].dist", "length"]);
    assert_parse_error(&err, "camera[1].dist");
}

#[test]
fn missing_extrinsics() {
    let err = rejected(&edit("t = [-0.5, 0.5, 3.0]\n", ""), &["camera[1].t"]);
    assert!(
        matches!(err, SceneError::MissingField { ref field, .. } if field == "camera[1].t"),
        "{err:?}"
    );
}

#[test]
fn calib_files_are_left_to_the_front_end() {
    let text = edit(
        "use = \"validate\"",
        "use = \"validate\"\ncalib = \"calib/side.yml\"",
    );
    let err = rejected(&text, &["camera[1].calib", "side", "puts them inline"]);
    assert!(
        matches!(err, SceneError::CalibNotSupported { index: 1, .. }),
        "{err:?}"
    );
}

#[test]
fn cloth_behind_a_camera() {
    let text = edit("t = [-0.5, 0.5, 3.0]", "t = [-0.5, 0.5, -0.5]");
    let err = rejected(&text, &["camera[1]", "side", "behind"]);
    match err {
        SceneError::ClothBehindCamera { index, z_cam, .. } => {
            assert_eq!(index, 1);
            assert!(z_cam <= 0.0, "z_cam {z_cam}");
        }
        other => panic!("expected ClothBehindCamera, got {other:?}"),
    }
}

#[test]
fn behind_check_is_skipped_when_the_pose_is_estimated() {
    let text = edit("t = [-0.5, 0.5, 3.0]", "t = [-0.5, 0.5, -0.5]").replace(
        "origin = [0.0, 0.0, 0.0]\nyaw_deg = 0.0",
        "initial = \"estimate\"",
    );
    assert_eq!(parse(&text).expect("valid").initial, InitialPose::Estimate);
}

#[test]
fn unknown_camera_use() {
    let err = rejected(
        &edit("use = \"validate\"", "use = \"test\""),
        &["camera[1].use", "test"],
    );
    assert_parse_error(&err, "camera[1].use");
}

#[test]
fn no_fit_camera() {
    let err = rejected(&edit("use = \"fit\"", "use = \"validate\""), &["fit"]);
    assert!(matches!(err, SceneError::NoFitCamera { .. }), "{err:?}");
}

#[test]
fn use_defaults_to_fit() {
    let s = parse(&edit("use = \"fit\"\n", "")).expect("valid");
    assert_eq!(s.cameras[0].usage, CameraUse::Fit);
}

#[test]
fn simulation_defaults() {
    let s = parse(&edit(
        "[simulation]\nsubsteps = 2\ncg_tolerance = 1e-6\n",
        "",
    ))
    .expect("valid");
    assert_eq!(s.sim, SimParams::default());
}

#[test]
fn adaptive_substeps() {
    let s = parse(&edit("substeps = 2", "substeps = \"adaptive\"")).expect("valid");
    assert_eq!(s.sim.substeps, Substeps::Adaptive { max: 64 });
    let s = parse(&edit(
        "substeps = 2",
        "substeps = \"adaptive\"\nmax_substeps = 16",
    ))
    .expect("valid");
    assert_eq!(s.sim.substeps, Substeps::Adaptive { max: 16 });
}

#[test]
fn substeps_must_be_a_positive_count_or_adaptive() {
    for bad in ["0", "-3"] {
        let err = rejected(
            &edit("substeps = 2", &format!("substeps = {bad}")),
            &["simulation.substeps"],
        );
        assert_invalid_value(&err, "simulation.substeps");
    }
    let err = rejected(
        &edit("substeps = 2", "substeps = \"often\""),
        &["simulation.substeps", "adaptive"],
    );
    assert_parse_error(&err, "simulation.substeps");
}

#[test]
fn simulation_values_are_checked() {
    for (line, field) in [
        ("max_substeps = 0", "simulation.max_substeps"),
        ("cg_max_iterations = 0", "simulation.cg_max_iterations"),
        ("max_strain = -1.0", "simulation.max_strain"),
    ] {
        let err = rejected(
            &edit("substeps = 2", &format!("substeps = 2\n{line}")),
            &[field],
        );
        assert_invalid_value(&err, field);
    }
    let err = rejected(
        &edit("cg_tolerance = 1e-6", "cg_tolerance = 0.0"),
        &["simulation.cg_tolerance"],
    );
    assert_invalid_value(&err, "simulation.cg_tolerance");
}

fn assert_round_trips(scene: &Scene) {
    let text = scene.to_toml_string();
    let back = parse(&text).unwrap_or_else(|e| panic!("written scene does not parse: {e}\n{text}"));
    assert_eq!(&back, scene, "round trip changed the scene:\n{text}");
}

#[test]
fn to_toml_string_round_trips() {
    let mut scene = parse(FIXTURE).expect("valid");
    assert_round_trips(&scene);

    // Awkward floats, an estimated pose, adaptive substeps, no bounds, no driven points.
    scene.fps = 29.97;
    scene.gravity = Vec3::new(1e-300, -9.81 * (1.0 + f64::EPSILON), 0.1 + 0.2);
    scene.fabric.drag = 1.0 / 3.0;
    scene.initial = InitialPose::Estimate;
    scene.sim.substeps = Substeps::Adaptive { max: 7 };
    scene.free.clear();
    scene.driven.clear();
    assert_round_trips(&scene);

    scene.initial = InitialPose::Known(Pose {
        origin: [-(2.0f64.sqrt() / 10.0), 0.0, 2.5e-7],
        yaw_deg: -33.3,
    });
    scene.free = vec![FreeParam {
        param: FabricParam::Density,
        min: 0.05,
        max: 0.5,
        log: false,
    }];
    assert_round_trips(&scene);
}

#[test]
fn results_serialise_as_the_format_shows() {
    let mut cameras = std::collections::BTreeMap::new();
    cameras.insert(
        "top".to_string(),
        CameraScore {
            xor: 0.011,
            iou: 0.989,
            usage: CameraUse::Fit,
        },
    );
    cameras.insert(
        "side".to_string(),
        CameraScore {
            xor: 0.02,
            iou: 0.98,
            usage: CameraUse::Validate,
        },
    );
    let result = RunResult {
        scene: "fixture".into(),
        fabric: Fabric::default(),
        initial_pose: Pose::default(),
        frames: vec![FrameResult {
            frame: 0,
            driven: vec![[0.0, 0.1, 0.2]],
            error: 0.011,
            cameras,
        }],
        total_error: 1.23,
        evaluations: 12345,
        wall_seconds: 42.0,
        workers: 2,
    };
    let json = serde_json::to_value(&result).expect("serialises");
    assert_eq!(json["frames"][0]["cameras"]["side"]["use"], "validate");
    assert!(
        json["frames"][0]["cameras"]["top"].get("use").is_none(),
        "fit cameras carry no use"
    );
    assert_eq!(json["fabric"]["stretch"], 500.0);
    assert_eq!(json["initial_pose"]["yaw_deg"], 0.0);
    let text = serde_json::to_string(&result).expect("serialises");
    let keys: Vec<_> = ["\"side\"", "\"top\""]
        .iter()
        .map(|k| text.find(k).expect("key"))
        .collect();
    assert!(keys[0] < keys[1], "camera keys in sorted order");
    let back: RunResult = serde_json::from_str(&text).expect("reads back");
    assert_eq!(back, result);
}

/// A result's numbers read back as written, to the bit, so a fit replayed from its
/// `result.json` is the fit. serde_json's default conversion reads this one a unit in the
/// last place low; the workspace enables its exact one (`float_roundtrip`).
#[test]
fn result_json_reads_every_number_back_to_the_bit() {
    let hard = 130.65331632653061_f64;
    let text = serde_json::to_string(&[hard, 0.1 + 0.2, 1.0 / 3.0]).expect("serialises");
    let back: Vec<f64> = serde_json::from_str(&text).expect("reads back");
    assert_eq!(
        back.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        [hard, 0.1 + 0.2, 1.0 / 3.0].map(f64::to_bits)
    );
}

mod round_trip {
    use proptest::prelude::*;

    use super::*;

    fn finite() -> impl Strategy<Value = f64> {
        prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO
    }

    proptest! {
        #[test]
        fn any_valid_values_round_trip(
            fps in 1e-3..1e4f64,
            gravity in [finite(), finite(), finite()],
            x in -0.5..0.5f64,
            z in -0.5..0.5f64,
            yaw_deg in -720.0..720.0f64,
            drag in 0.0..1e3f64,
            (min, width) in (1e-9..1e3f64, 1e-9..1e6f64),
            log in any::<bool>(),
            substeps in prop_oneof![
                (1u32..100).prop_map(Substeps::Fixed),
                (1u32..1000).prop_map(|max| Substeps::Adaptive { max }),
            ],
            cg_tolerance in 1e-12..1.0f64,
        ) {
            let mut scene = parse(FIXTURE).expect("valid");
            scene.fps = fps;
            scene.gravity = Vec3::from(gravity);
            scene.initial = InitialPose::Known(Pose { origin: [x, 0.0, z], yaw_deg });
            scene.fabric.drag = drag;
            scene.free[0].min = min;
            scene.free[0].max = min + width;
            scene.free[0].log = log;
            scene.sim.substeps = substeps;
            scene.sim.cg_tolerance = cg_tolerance;
            prop_assume!(scene.free[0].min < scene.free[0].max);
            let text = scene.to_toml_string();
            let back = parse(&text).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
            prop_assert_eq!(back, scene);
        }
    }
}

#[test]
fn self_collision_is_off_by_default_and_thickness_defaults_to_5_mm() {
    assert_eq!(parse(FIXTURE).expect("valid").sim.self_collision, None);
    let on = parse(&edit(
        "yaw_deg = 0.0\n",
        "yaw_deg = 0.0\nself_collision = true\n",
    ))
    .expect("valid");
    assert_eq!(
        on.sim.self_collision,
        Some(SelfCollisionParams { thickness: 0.005 })
    );
    let thick = parse(&edit(
        "yaw_deg = 0.0\n",
        "yaw_deg = 0.0\nself_collision = true\nthickness = 0.01\n",
    ))
    .expect("valid");
    assert_eq!(
        thick.sim.self_collision,
        Some(SelfCollisionParams { thickness: 0.01 })
    );
    // A thickness with self-collision off is checked and kept out of the simulation.
    let off = parse(&edit(
        "yaw_deg = 0.0\n",
        "yaw_deg = 0.0\nself_collision = false\nthickness = 0.01\n",
    ))
    .expect("valid");
    assert_eq!(off.sim.self_collision, None);
}

#[test]
fn thickness_must_be_finite_positive_and_thinner_than_the_grid() {
    // The fixture's cells are 0.25 × 0.267 m: 0.18 m from a particle to the nearest triangle
    // it is not part of.
    for bad in ["0.0", "-0.001", "nan", "inf", "0.2"] {
        let text = edit(
            "yaw_deg = 0.0\n",
            &format!("yaw_deg = 0.0\nself_collision = true\nthickness = {bad}\n"),
        );
        let err = rejected(&text, &["cloth.thickness"]);
        assert_invalid_value(&err, "cloth.thickness");
    }
    let err = rejected(
        &edit(
            "yaw_deg = 0.0\n",
            "yaw_deg = 0.0\nself_collision = \"yes\"\n",
        ),
        &["cloth.self_collision"],
    );
    assert_parse_error(&err, "cloth.self_collision");
}

#[test]
fn self_collision_round_trips() {
    let mut scene = parse(FIXTURE).expect("valid");
    scene.sim.self_collision = Some(SelfCollisionParams { thickness: 0.0031 });
    assert_round_trips(&scene);
    assert!(scene.to_toml_string().contains("self_collision = true"));
}

/// The fixture with a `[tracking]` table of `body` appended.
fn with_tracking(body: &str) -> String {
    format!("{FIXTURE}\n[tracking]\n{body}\n")
}

#[test]
fn tracking_is_absent_by_default() {
    assert_eq!(parse(FIXTURE).unwrap().tracking, None);
}

#[test]
fn tracking_defaults_to_a_linear_law_and_the_default_softening() {
    let s = parse(&with_tracking(
        "tracks = \"tracks/reference.json\"\nstiffness = 40.0",
    ))
    .expect("valid tracking");
    assert_eq!(
        s.tracking,
        Some(TrackingSettings {
            tracks: "tracks/reference.json".into(),
            attractor: crate::tracks::AttractorSettings::linear(40.0),
            score: 0.0,
        })
    );
    assert_round_trips(&s);
}

#[test]
fn tracking_reads_every_law_and_round_trips() {
    use crate::dynamics::AttractionLaw;
    for (name, law) in [
        ("linear", AttractionLaw::Linear),
        ("reciprocal", AttractionLaw::Reciprocal),
        ("inverse-square", AttractionLaw::InverseSquare),
    ] {
        let s = parse(&with_tracking(&format!(
            "tracks = \"t.json\"\nlaw = \"{name}\"\nstiffness = 0.5\nsoftening = 0.02"
        )))
        .expect("valid tracking");
        let a = s.tracking.as_ref().unwrap().attractor;
        assert_eq!(
            (a.law, a.stiffness, a.softening),
            (law, 0.5, 0.02),
            "{name}"
        );
        assert_round_trips(&s);
    }
}

#[test]
fn tracking_stiffness_is_required_and_checked() {
    let err = rejected(&with_tracking("tracks = \"t.json\""), &["stiffness"]);
    assert!(matches!(err, SceneError::Parse { .. }), "{err:?}");
    for bad in ["-1.0", "nan", "inf"] {
        let err = rejected(
            &with_tracking(&format!("tracks = \"t.json\"\nstiffness = {bad}")),
            &["tracking.stiffness"],
        );
        assert_invalid_value(&err, "tracking.stiffness");
    }
    // Zero is allowed: the tracks are loaded but pull with no force.
    parse(&with_tracking("tracks = \"t.json\"\nstiffness = 0.0")).expect("zero stiffness");
}

#[test]
fn tracking_softening_must_be_positive_and_finite() {
    for bad in ["0.0", "-0.01", "nan"] {
        let err = rejected(
            &with_tracking(&format!(
                "tracks = \"t.json\"\nstiffness = 1.0\nsoftening = {bad}"
            )),
            &["tracking.softening"],
        );
        assert_invalid_value(&err, "tracking.softening");
    }
}

#[test]
fn tracking_force_cap_defaults_is_read_and_must_be_positive() {
    let default = parse(&with_tracking("tracks = \"t.json\"\nstiffness = 1.0")).expect("valid");
    assert_eq!(
        default.tracking.as_ref().unwrap().attractor.max_force,
        crate::tracks::AttractorSettings::DEFAULT_MAX_FORCE
    );
    for (text, expected) in [("0.25", 0.25), ("inf", f64::INFINITY)] {
        let s = parse(&with_tracking(&format!(
            "tracks = \"t.json\"\nstiffness = 1.0\nmax_force = {text}"
        )))
        .expect("valid cap");
        assert_eq!(s.tracking.as_ref().unwrap().attractor.max_force, expected);
        assert_round_trips(&s);
    }
    for bad in ["0.0", "-1.0", "nan"] {
        let err = rejected(
            &with_tracking(&format!(
                "tracks = \"t.json\"\nstiffness = 1.0\nmax_force = {bad}"
            )),
            &["tracking.max_force"],
        );
        assert_invalid_value(&err, "tracking.max_force");
    }
}

#[test]
fn tracking_score_defaults_to_zero_is_read_and_must_be_finite_and_non_negative() {
    let default = parse(&with_tracking("tracks = \"t.json\"\nstiffness = 1.0")).expect("valid");
    assert_eq!(default.tracking.as_ref().unwrap().score, 0.0);
    assert_round_trips(&default);
    let s = parse(&with_tracking(
        "tracks = \"t.json\"\nstiffness = 0.0\nscore = 0.5",
    ))
    .expect("a score without a pull");
    assert_eq!(s.tracking.as_ref().unwrap().score, 0.5);
    assert_round_trips(&s);
    for bad in ["-0.1", "nan", "inf"] {
        let err = rejected(
            &with_tracking(&format!(
                "tracks = \"t.json\"\nstiffness = 1.0\nscore = {bad}"
            )),
            &["tracking.score"],
        );
        assert_invalid_value(&err, "tracking.score");
    }
}

#[test]
fn tracking_path_is_required_and_stays_inside_the_scene() {
    let err = rejected(&with_tracking("stiffness = 1.0"), &["tracks"]);
    assert!(matches!(err, SceneError::Parse { .. }), "{err:?}");
    for bad in ["", "../t.json", "/abs/t.json", "./t.json"] {
        let err = rejected(
            &with_tracking(&format!("tracks = {bad:?}\nstiffness = 1.0")),
            &["tracking.tracks"],
        );
        assert_invalid_value(&err, "tracking.tracks");
    }
}

#[test]
fn tracking_rejects_unknown_fields_and_laws() {
    let err = rejected(
        &with_tracking("tracks = \"t.json\"\nstiffness = 1.0\nstifness = 2.0"),
        &["stifness"],
    );
    assert_parse_error(&err, "tracking.stifness");
    let err = rejected(
        &with_tracking("tracks = \"t.json\"\nstiffness = 1.0\nlaw = \"quadratic\""),
        &["quadratic"],
    );
    assert!(matches!(err, SceneError::Parse { .. }), "{err:?}");
}

/// The fixture with a `[silhouette_pull]` table of `body` appended.
fn with_pull(body: &str) -> String {
    format!("{FIXTURE}\n[silhouette_pull]\n{body}\n")
}

#[test]
fn silhouette_pull_is_absent_by_default_and_reads_its_reach() {
    assert_eq!(parse(FIXTURE).unwrap().silhouette_pull, None);
    let s = parse(&with_pull("rate = 50.0")).expect("valid pull");
    assert_eq!(
        s.silhouette_pull,
        Some(SilhouettePull {
            rate: 50.0,
            reach: SilhouettePull::DEFAULT_REACH,
        })
    );
    assert_round_trips(&s);
    let s = parse(&with_pull("rate = 0.0\nreach = 5")).expect("valid pull");
    assert_eq!(s.silhouette_pull.map(|p| p.reach), Some(5));
    assert_round_trips(&s);
}

#[test]
fn silhouette_pull_rate_and_reach_are_checked() {
    let err = rejected(&with_pull("reach = 5"), &["rate"]);
    assert!(matches!(err, SceneError::Parse { .. }), "{err:?}");
    for bad in ["-1.0", "nan", "inf"] {
        let err = rejected(
            &with_pull(&format!("rate = {bad}")),
            &["silhouette_pull.rate"],
        );
        assert_invalid_value(&err, "silhouette_pull.rate");
    }
    let err = rejected(
        &with_pull("rate = 1.0\nreach = 0"),
        &["silhouette_pull.reach"],
    );
    assert_invalid_value(&err, "silhouette_pull.reach");
    rejected(&with_pull("rate = 1.0\nstiffness = 2.0"), &["stiffness"]);
}

#[test]
fn a_coarsened_scene_keeps_the_aspect_and_the_driven_points_places() {
    let text = edit("resolution = [5, 4]", "resolution = [21, 11]")
        .replace("particle = [4, 3]", "particle = [20, 10]");
    let fine = parse(&text).expect("scene parses");
    let coarse = fine.coarsened(11).expect("a coarser grid");
    assert_eq!((coarse.grid.nu, coarse.grid.nv), (11, 6));
    assert_eq!((coarse.grid.width, coarse.grid.height), (1.0, 0.8));
    let places: Vec<_> = coarse
        .driven
        .iter()
        .map(|d| (d.particle, d.index))
        .collect();
    assert_eq!(places, [((0, 0), 0), ((10, 5), 65)]);
    assert_eq!(coarse.driven[1].trajectory, fine.driven[1].trajectory);
    assert_eq!(coarse.cameras, fine.cameras);
    // No larger grid, and no grid where two driven points would meet.
    assert_eq!(fine.coarsened(21), None);
    let close = parse(&text.replace("particle = [0, 0]", "particle = [19, 10]")).unwrap();
    assert_eq!(close.coarsened(11), None);
}

fn with_print(body: &str) -> String {
    format!("{FIXTURE}\n[print]\n{body}\n")
}

#[test]
fn print_is_absent_by_default_read_when_given_and_round_trips() {
    assert_eq!(parse(FIXTURE).unwrap().print, None);
    let s = parse(&with_print("masks = \"prints\"\nweight = 0.01")).expect("valid");
    assert_eq!(
        s.print,
        Some(PrintSettings {
            masks: "prints".into(),
            weight: 0.01
        })
    );
    assert_round_trips(&s);
}

#[test]
fn print_weight_must_be_finite_and_positive_and_its_masks_inside_the_scene() {
    for bad in ["0.0", "-0.1", "nan", "inf"] {
        let err = rejected(
            &with_print(&format!("masks = \"prints\"\nweight = {bad}")),
            &["print.weight"],
        );
        assert_invalid_value(&err, "print.weight");
    }
    for bad in ["", "../prints", "/abs/prints", "./prints"] {
        let err = rejected(
            &with_print(&format!("masks = {bad:?}\nweight = 0.01")),
            &["print.masks"],
        );
        assert_invalid_value(&err, "print.masks");
    }
    let err = rejected(&with_print("weight = 0.01"), &["masks"]);
    assert!(matches!(err, SceneError::Parse { .. }), "{err:?}");
    let err = rejected(
        &with_print("masks = \"prints\"\nweight = 0.01\nwieght = 1.0"),
        &["wieght"],
    );
    assert_parse_error(&err, "print.wieght");
}
