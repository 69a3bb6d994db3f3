//! Scene directories on disk: one test per defect, plus round trips of every file we write.

mod util;

use std::path::Path;

use clothfit_cloth::io::{
    load_scene, mask_path, masks_file, read_mask_png, read_obj, read_truth_driven,
    read_truth_fabric, write_mask_png, write_obj, write_scene, write_truth_driven,
    write_truth_fabric,
};
use clothfit_cloth::math::{Real, Vec3};
use clothfit_cloth::model::{ClothGrid, Fabric, Pose};
use clothfit_cloth::raster::BitMask;
use clothfit_cloth::scene::SceneError;
use util::{default_mask, MaskFile, SceneDirBuilder, CAMERAS, FRAMES, SIZE, TRAJECTORY};

/// Loads a directory that must fail; checks the message names each of `names`.
fn rejected(dir: &Path, names: &[&str]) -> SceneError {
    let err = load_scene(dir).expect_err("scene should be rejected");
    let msg = err.to_string();
    for name in names {
        assert!(msg.contains(name), "message does not name {name:?}: {msg}");
    }
    err
}

fn display(path: &Path) -> String {
    path.display().to_string()
}

#[test]
fn a_valid_scene_loads() {
    let dir = SceneDirBuilder::new().build();
    let data = load_scene(dir.path()).expect("valid scene");
    assert_eq!(data.scene.name, "fixture");
    assert_eq!(data.masks.len(), CAMERAS.len());
    for (camera, masks) in data.masks.iter().enumerate() {
        assert_eq!(masks.len(), FRAMES as usize);
        for frame in 0..FRAMES {
            assert_eq!(data.mask(camera, frame), &default_mask(frame));
        }
    }
    assert_eq!(data.trajectories[0], None);
    let known = data.trajectories[1]
        .as_ref()
        .expect("driven[1] has a trajectory");
    assert_eq!(known.len(), FRAMES as usize);
    assert_eq!(known[2], Vec3::new(1.0, 0.1 * 2.0, 0.8));
}

#[test]
fn missing_scene_file() {
    let dir = tempfile::tempdir().expect("temp dir");
    let err = rejected(dir.path(), &[&display(&dir.path().join("scene.toml"))]);
    assert!(matches!(err, SceneError::Read { .. }), "{err:?}");
}

#[test]
fn unknown_fabric_field_names_the_file_and_field() {
    let dir = SceneDirBuilder::new()
        .edit("stretch = 500.0", "strech = 500.0")
        .build();
    let file = display(&dir.join("scene.toml"));
    let err = rejected(dir.path(), &[&file, "strech", "fabric.strech"]);
    assert!(matches!(err, SceneError::Parse { .. }), "{err:?}");
}

#[test]
fn missing_mask() {
    let dir = SceneDirBuilder::new()
        .mask("side", 2, MaskFile::Missing)
        .build();
    let path = mask_path(dir.path(), "side", 2);
    let err = rejected(dir.path(), &[&display(&path), "\"side\"", "frame 2"]);
    assert!(
        matches!(err, SceneError::MissingMask { ref camera, frame: 2, .. } if camera == "side"),
        "{err:?}"
    );
}

#[test]
fn mask_that_does_not_decode() {
    let dir = SceneDirBuilder::new()
        .mask("top", 1, MaskFile::Bytes(b"not a png".to_vec()))
        .build();
    let path = mask_path(dir.path(), "top", 1);
    let err = rejected(dir.path(), &[&display(&path), "\"top\"", "frame 1"]);
    assert!(
        matches!(err, SceneError::MaskDecode { frame: 1, .. }),
        "{err:?}"
    );
}

#[test]
fn mask_of_the_wrong_size() {
    let small = BitMask::from_fn(32, SIZE.1, |x, _| x < 8);
    let dir = SceneDirBuilder::new()
        .mask("side", 1, MaskFile::Mask(small))
        .build();
    let path = mask_path(dir.path(), "side", 1);
    let err = rejected(
        dir.path(),
        &[&display(&path), "\"side\"", "frame 1", "32×48", "64×48"],
    );
    match err {
        SceneError::MaskSize {
            expected, found, ..
        } => {
            assert_eq!((expected, found), ((64, 48), (32, 48)));
        }
        other => panic!("expected MaskSize, got {other:?}"),
    }
}

#[test]
fn first_frame_without_cloth() {
    let empty = BitMask::new(SIZE.0, SIZE.1);
    let dir = SceneDirBuilder::new()
        .mask("top", 0, MaskFile::Mask(empty))
        .build();
    let path = mask_path(dir.path(), "top", 0);
    let err = rejected(dir.path(), &[&display(&path), "\"top\"", "frame 0"]);
    assert!(
        matches!(err, SceneError::EmptyFirstMask { ref camera, .. } if camera == "top"),
        "{err:?}"
    );
}

#[test]
fn later_frames_may_be_empty() {
    let empty = BitMask::new(SIZE.0, SIZE.1);
    let dir = SceneDirBuilder::new()
        .mask("top", 2, MaskFile::Mask(empty))
        .build();
    let data = load_scene(dir.path()).expect("valid");
    assert_eq!(data.mask(0, 2).count_ones(), 0);
}

#[test]
fn colour_masks_count_any_bright_channel() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("rgba.png");
    // Red only, green only, dark, and dark with full alpha (alpha is not a colour).
    let img = image::RgbaImage::from_fn(4, 1, |x, _| {
        image::Rgba(match x {
            0 => [200, 0, 0, 255],
            1 => [0, 128, 0, 0],
            2 => [127, 127, 127, 255],
            _ => [0, 0, 0, 255],
        })
    });
    img.save(&path).expect("write png");
    let mask = read_mask_png(&path).expect("decodes");
    let bits: Vec<bool> = (0..4).map(|x| mask.get(x, 0)).collect();
    assert_eq!(bits, [true, true, false, false]);
}

#[test]
fn masks_round_trip_through_png() {
    let dir = tempfile::tempdir().expect("temp dir");
    // Wider than one 64-bit word, with a ragged last word.
    let mask = BitMask::from_fn(131, 7, |x, y| (x * 7 + y * 3) % 5 == 0);
    let path = dir.path().join("nested/dir/mask.png");
    write_mask_png(&path, &mask).expect("writes");
    assert_eq!(read_mask_png(&path).expect("reads"), mask);
    let img = image::open(&path).expect("a png");
    assert!(
        matches!(img, image::DynamicImage::ImageLuma8(_)),
        "written as 8-bit grey"
    );
}

#[test]
fn trajectory_missing_a_frame() {
    let dir = SceneDirBuilder::new()
        .trajectory("frame,x,y,z\n0,1,0,0.8\n2,1,0.2,0.8\n")
        .build();
    let path = dir.join(TRAJECTORY);
    let err = rejected(dir.path(), &[&display(&path), "frame 1"]);
    assert!(
        matches!(err, SceneError::MissingFrame { frame: 1, .. }),
        "{err:?}"
    );
}

#[test]
fn trajectory_with_a_non_finite_value() {
    let dir = SceneDirBuilder::new()
        .trajectory("frame,x,y,z\n0,1,0,0.8\n1,1,NaN,0.8\n2,1,0.2,0.8\n")
        .build();
    let path = dir.join(TRAJECTORY);
    let err = rejected(dir.path(), &[&display(&path), "frame 1"]);
    assert!(
        matches!(
            err,
            SceneError::NonFiniteSample {
                frame: 1,
                line: 3,
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn trajectory_without_its_header() {
    let dir = SceneDirBuilder::new()
        .trajectory("0,1,0,0.8\n1,1,0.1,0.8\n2,1,0.2,0.8\n")
        .build();
    let path = dir.join(TRAJECTORY);
    let err = rejected(dir.path(), &[&display(&path), "frame,x,y,z"]);
    assert!(matches!(err, SceneError::Syntax { line: 1, .. }), "{err:?}");
}

#[test]
fn trajectory_with_a_malformed_row() {
    let dir = SceneDirBuilder::new()
        .trajectory("frame,x,y,z\n0,1,0,0.8\n1,1,0.1\n2,1,0.2,0.8\n")
        .build();
    let path = dir.join(TRAJECTORY);
    let err = rejected(dir.path(), &[&display(&path)]);
    assert!(matches!(err, SceneError::Syntax { line: 3, .. }), "{err:?}");
}

#[test]
fn trajectory_with_a_repeated_frame() {
    let dir = SceneDirBuilder::new()
        .trajectory("frame,x,y,z\n0,1,0,0.8\n0,1,0,0.8\n1,1,0,0.8\n2,1,0,0.8\n")
        .build();
    let err = rejected(dir.path(), &[&display(&dir.join(TRAJECTORY)), "frame 0"]);
    assert!(matches!(err, SceneError::Syntax { line: 3, .. }), "{err:?}");
}

#[test]
fn trajectory_file_missing() {
    let dir = SceneDirBuilder::new()
        .edit("driven/1.csv", "driven/9.csv")
        .build();
    let err = rejected(dir.path(), &[&display(&dir.join("driven/9.csv"))]);
    assert!(matches!(err, SceneError::Read { .. }), "{err:?}");
}

#[test]
fn trajectory_rows_past_the_last_frame_are_ignored() {
    let dir = SceneDirBuilder::new()
        .trajectory("frame, x, y, z\n3,9,9,9\n2,1,0.2,0.8\n1,1,0.1,0.8\n0,1,0,0.8\n")
        .build();
    let data = load_scene(dir.path()).expect("valid");
    let known = data.trajectories[1].as_ref().expect("known");
    assert_eq!(known.len(), 3);
    assert_eq!(known[0], Vec3::new(1.0, 0.0, 0.8));
}

#[test]
fn written_scenes_load_back_equal() {
    let dir = SceneDirBuilder::new().build();
    let data = load_scene(dir.path()).expect("valid");
    let copy = tempfile::tempdir().expect("temp dir");
    write_scene(copy.path(), &data.scene).expect("writes");
    let text = std::fs::read_to_string(copy.path().join("scene.toml")).expect("written");
    let back =
        clothfit_cloth::scene::Scene::from_toml_str(&text, Path::new("copy")).expect("parses");
    assert_eq!(back, data.scene);
}

#[test]
fn obj_round_trips_with_and_without_uvs() {
    let grid = ClothGrid::new(4, 3, 1.3, 0.7);
    let positions = grid.flat_positions(&Pose {
        origin: [0.1, 0.0, -0.2],
        yaw_deg: 17.0,
    });
    let uvs: Vec<(Real, Real)> = (0..grid.len()).map(|k| grid.uv(k)).collect();
    let triangles = grid.triangles();
    let dir = tempfile::tempdir().expect("temp dir");
    for (name, uvs) in [("plain.obj", None), ("uv.obj", Some(&uvs[..]))] {
        let path = dir.path().join("mesh").join(name);
        write_obj(&path, &positions, uvs, &triangles).expect("writes");
        let (p, t) = read_obj(&path).expect("reads");
        assert_eq!(p, positions, "{name}: positions must round-trip exactly");
        assert_eq!(t, triangles, "{name}");
        let text = std::fs::read_to_string(&path).expect("written");
        assert_eq!(
            text.lines().filter(|l| l.starts_with("vt ")).count(),
            if uvs.is_some() { 12 } else { 0 }
        );
        let face = text
            .lines()
            .find(|l| l.starts_with("f "))
            .expect("has faces");
        let [a, c, b] = triangles[0].map(|i| i + 1);
        let expected = if uvs.is_some() {
            format!("f {a}/{a} {c}/{c} {b}/{b}")
        } else {
            format!("f {a} {c} {b}")
        };
        assert_eq!(face, expected, "{name}: 1-based faces");
    }
}

#[test]
fn obj_reader_handles_polygons_and_relative_indices() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("quad.obj");
    let text = "# a quad\no quad\nv 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nvn 0 1 0\nf 1//1 2//1 3//1 4//1\nf -4 -3 -2\n";
    std::fs::write(&path, text).expect("write");
    let (p, t) = read_obj(&path).expect("reads");
    assert_eq!(p.len(), 4);
    assert_eq!(t, [[0, 1, 2], [0, 2, 3], [0, 1, 2]]);
}

#[test]
fn obj_reader_rejects_a_face_past_the_vertices() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("bad.obj");
    std::fs::write(&path, "v 0 0 0\nv 1 0 0\nv 1 0 1\nf 1 2 4\n").expect("write");
    let err = read_obj(&path).expect_err("rejected");
    assert!(matches!(err, SceneError::Syntax { line: 4, .. }), "{err:?}");
    assert!(err.to_string().contains(&display(&path)), "{err}");
}

#[test]
fn obj_writer_rejects_mismatched_uvs() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("bad.obj");
    let positions = [Vec3::zeros(), Vec3::x(), Vec3::z()];
    let err =
        write_obj(&path, &positions, Some(&[(0.0, 0.0)]), &[[0, 1, 2]]).expect_err("rejected");
    assert!(matches!(err, SceneError::InvalidData { .. }), "{err:?}");
    let err = write_obj(&path, &positions, None, &[[0, 1, 3]]).expect_err("rejected");
    assert!(matches!(err, SceneError::InvalidData { .. }), "{err:?}");
}

#[test]
fn truth_driven_csv_round_trips() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("truth/driven.csv");
    let positions: Vec<Vec<Vec3>> = (0..4)
        .map(|f| {
            (0..2)
                .map(|k| Vec3::new(f as Real / 3.0, 0.1 * k as Real, -1e-9 * f as Real))
                .collect()
        })
        .collect();
    write_truth_driven(&path, &positions).expect("writes");
    let header = std::fs::read_to_string(&path).expect("written");
    assert!(header.starts_with("frame,index,x,y,z\n"), "{header}");
    assert_eq!(read_truth_driven(&path).expect("reads"), positions);
}

#[test]
fn truth_driven_csv_must_be_complete() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("driven.csv");
    std::fs::write(
        &path,
        "frame,index,x,y,z\n0,0,0,0,0\n0,1,0,0,0\n2,0,0,0,0\n2,1,0,0,0\n",
    )
    .expect("write");
    let err = read_truth_driven(&path).expect_err("rejected");
    assert!(
        matches!(err, SceneError::MissingFrame { frame: 1, .. }),
        "{err:?}"
    );
}

#[test]
fn truth_fabric_round_trips() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("truth/fabric.toml");
    let fabric = Fabric {
        stretch: 800.0 + 1.0 / 3.0,
        bend: 1.0 / 7.0,
        drag: 0.01,
        ..Fabric::default()
    };
    write_truth_fabric(&path, &fabric).expect("writes");
    assert_eq!(read_truth_fabric(&path).expect("reads"), fabric);

    std::fs::write(&path, "strech = 5.0\n").expect("write");
    let err = read_truth_fabric(&path).expect_err("rejected");
    assert!(matches!(err, SceneError::Parse { .. }), "{err:?}");
    assert!(
        err.to_string().contains("strech") && err.to_string().contains(&display(&path)),
        "{err}"
    );
}

/// A scene whose `scene.toml` ends with a `[tracking]` table naming `tracks/t.json`, which
/// holds `json` (or is absent when `json` is `None`).
fn tracked_scene(json: Option<&str>) -> util::SceneDir {
    let dir = SceneDirBuilder::new().build();
    let toml = dir.join("scene.toml");
    let mut text = std::fs::read_to_string(&toml).expect("scene.toml");
    text += "\n[tracking]\ntracks = \"tracks/t.json\"\nstiffness = 10.0\n";
    std::fs::write(&toml, text).expect("write scene.toml");
    if let Some(json) = json {
        std::fs::create_dir_all(dir.join("tracks")).expect("mkdir tracks");
        std::fs::write(dir.join("tracks/t.json"), json).expect("write tracks");
    }
    dir
}

const OBSERVATION: &str =
    r#"{"anchor":{"rest":{"x":0.2,"z":0.3}},"target":{"point":{"position":[0.2,0.1,0.3]}}}"#;

#[test]
fn a_scene_without_tracking_loads_no_tracks() {
    let dir = SceneDirBuilder::new().build();
    let data = load_scene(dir.path()).expect("valid");
    assert_eq!((data.scene.tracking, data.tracks), (None, None));
}

#[test]
fn tracks_load_and_may_cover_more_frames_than_the_scene() {
    // Five frames of tracks for a three-frame scene: the extra ones are kept and never used.
    let frames = vec![format!("[{OBSERVATION}]"); FRAMES as usize + 2].join(",");
    let dir = tracked_scene(Some(&format!(r#"{{"method":"m","frames":[{frames}]}}"#)));
    let data = load_scene(dir.path()).expect("valid");
    let tracks = data.tracks.expect("tracks loaded");
    assert_eq!((tracks.method.as_str(), tracks.frames.len()), ("m", 5));
    assert_eq!(tracks.frame(1).len(), 1);
}

#[test]
fn a_missing_tracks_file_is_named() {
    let dir = tracked_scene(None);
    let err = rejected(dir.path(), &[&display(&dir.join("tracks/t.json"))]);
    assert!(matches!(err, SceneError::Read { .. }), "{err:?}");
}

#[test]
fn a_malformed_tracks_file_is_named() {
    let dir = tracked_scene(Some(r#"{"method":"m","frames":[[{"anchor":1}]]}"#));
    let err = rejected(dir.path(), &[&display(&dir.join("tracks/t.json"))]);
    assert!(matches!(err, SceneError::Tracks(_)), "{err:?}");
}

#[test]
fn a_bad_value_in_the_tracks_file_names_the_observation() {
    let bad = OBSERVATION.replace(
        r#"{"point":{"position":[0.2,0.1,0.3]}}"#,
        r#"{"ray":{"origin":[0,2,0],"direction":[0,0,0]}}"#,
    );
    let dir = tracked_scene(Some(&format!(
        r#"{{"method":"m","frames":[[],[{OBSERVATION},{bad}]]}}"#
    )));
    let err = rejected(
        dir.path(),
        &[
            &display(&dir.join("tracks/t.json")),
            "frames[1][1].target.ray.direction",
        ],
    );
    assert!(matches!(err, SceneError::Tracks(_)), "{err:?}");
}

/// A scene with `[print]` whose fit camera `top` has print masks for `frames` (the first plain).
fn printed_scene(frames: std::ops::Range<u32>) -> util::SceneDir {
    let dir = SceneDirBuilder::new().build();
    let toml = std::fs::read_to_string(dir.join("scene.toml")).unwrap();
    std::fs::write(
        dir.join("scene.toml"),
        format!("{toml}\n[print]\nmasks = \"prints\"\nweight = 0.01\n"),
    )
    .unwrap();
    for frame in frames {
        let print = BitMask::from_fn(SIZE.0, SIZE.1, |x, y| frame > 0 && x == y);
        let path = dir
            .path()
            .join(masks_file(Path::new("prints"), "top", frame));
        write_mask_png(&path, &print).unwrap();
    }
    dir
}

#[test]
fn a_scene_with_a_print_loads_its_fit_cameras_prints() {
    let dir = printed_scene(0..FRAMES);
    let data = load_scene(dir.path()).expect("valid scene");
    let prints = data.prints.expect("the scene has prints");
    assert_eq!(prints[0].len(), FRAMES as usize, "the fit camera's");
    assert_eq!(prints[0][0].count_ones(), 0, "a plain print is allowed");
    assert_eq!(prints[0][2].count_ones(), u64::from(SIZE.1), "the diagonal");
    assert!(prints[1].is_empty(), "none for the validation camera");
    assert_eq!(
        load_scene(SceneDirBuilder::new().build().path())
            .unwrap()
            .prints,
        None
    );
}

#[test]
fn a_missing_print_names_its_file() {
    let dir = printed_scene(0..2);
    let path = dir.path().join(masks_file(Path::new("prints"), "top", 2));
    let err = rejected(dir.path(), &[&display(&path), "\"top\"", "frame 2"]);
    assert!(
        matches!(err, SceneError::MissingMask { frame: 2, .. }),
        "{err:?}"
    );
}
