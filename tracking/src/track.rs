//! The trackers: each turns footage into [`Tracks`], one [`Observation`] per feature seen in
//! a frame, plus what was seen where ([`Seen`]) for error reports.

use std::collections::HashMap;
use std::fmt;
use std::str::FromStr;

use clothfit_cloth::math::{Real, Vec3};
use clothfit_cloth::tracks::{Anchor, Observation, Target, Tracks};
use opencv::core::{self, Mat, Point2f, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::prelude::*;
use opencv::video;

use crate::error::{CvContext, TrackingError};
use crate::features::{owner_ratio_matches, ratio_matches, stack};
use crate::footage::Footage;
use crate::rays::{triangulate, Ray};

/// A tracking method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Method {
    /// 3-D markers: features matched across cameras at frame 0, tracked against frame 0 in
    /// each camera, triangulated from every camera that sees them.
    Markers,
    /// Each frame's SIFT features matched against frame 0's (the reference).
    Reference,
    /// Each frame matched against the features tracked in the frame before.
    FrameToFrame,
    /// Each frame matched against every feature tracked in the last [`TrackerParams::history`]
    /// frames and frame 0.
    MultiReference,
    /// Lucas–Kanade optical flow of frame 0's features, frame to frame.
    Lk,
    /// SIFT matches between consecutive frames only, with no identity: the cloth point is
    /// where the earlier frame's ray meets the simulated cloth.
    Uvless,
    /// Lucas–Kanade flow of each frame's fresh features into the next frame, uv-less.
    LkUvless,
}

impl Method {
    pub const ALL: [Method; 7] = [
        Method::Markers,
        Method::Reference,
        Method::FrameToFrame,
        Method::MultiReference,
        Method::Lk,
        Method::Uvless,
        Method::LkUvless,
    ];

    /// The method's name in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Method::Markers => "markers",
            Method::Reference => "reference",
            Method::FrameToFrame => "frame-to-frame",
            Method::MultiReference => "multi-reference",
            Method::Lk => "lk",
            Method::Uvless => "uvless",
            Method::LkUvless => "lk-uvless",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = String;

    fn from_str(s: &str) -> Result<Method, String> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                let names: Vec<_> = Method::ALL.iter().map(|m| m.name()).collect();
                format!(
                    "unknown tracking method `{s}` (one of {})",
                    names.join(", ")
                )
            })
    }
}

/// Trackers' settings, with defaults for 640 × 480 footage of a 1 m cloth at 25 fps.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackerParams {
    /// Lowe's ratio: a match is kept when its distance is below this times the second best's.
    /// Default 0.75.
    pub ratio: f32,
    /// Largest image motion of a feature per frame, px. Default 15: a 1 m/s swing seen from
    /// 3 m at f = 500 px moves about 7 px a frame at 25 fps.
    pub max_motion_px: f32,
    /// Largest world motion of a marker per frame, m. Default 0.1.
    pub max_motion_m: Real,
    /// Rays of one marker must pass within this of it, m. Default 0.01.
    pub marker_spread: Real,
    /// Frames a multi-reference tracker looks back. Default 20.
    pub history: u32,
    /// SIFT features per frame and camera (0: all). Default 0.
    pub max_features: i32,
    /// Largest forward–backward disagreement of a Lucas–Kanade track, px. Default 1.
    pub lk_max_error: f32,
}

impl Default for TrackerParams {
    fn default() -> Self {
        TrackerParams {
            ratio: 0.75,
            max_motion_px: 15.0,
            max_motion_m: 0.1,
            marker_spread: 0.01,
            history: 20,
            max_features: 0,
            lk_max_error: 1.0,
        }
    }
}

/// Where an observation was seen: the camera (`None` for a triangulated marker) and the
/// image point there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seen {
    pub camera: Option<usize>,
    pub pixel: [f32; 2],
}

/// A tracker's output: the tracks, and `seen[f][k]` for `tracks.frames[f][k]`.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackRun {
    pub tracks: Tracks,
    pub seen: Vec<Vec<Seen>>,
}

impl TrackRun {
    fn new(method: Method, frames: u32) -> TrackRun {
        TrackRun {
            tracks: Tracks {
                method: method.name().to_string(),
                frames: vec![Vec::new(); frames as usize],
            },
            seen: vec![Vec::new(); frames as usize],
        }
    }

    fn push(&mut self, frame: u32, observation: Observation, seen: Seen) {
        self.tracks.frames[frame as usize].push(observation);
        self.seen[frame as usize].push(seen);
    }
}

/// Runs `method` over `footage`.
pub fn track(
    footage: &mut Footage,
    method: Method,
    params: &TrackerParams,
) -> Result<TrackRun, TrackingError> {
    let mut run = TrackRun::new(method, footage.frames);
    match method {
        Method::Markers => markers(footage, params, &mut run)?,
        Method::Uvless | Method::LkUvless => {
            for c in 0..footage.cameras.len() {
                uvless(footage, c, method, params, &mut run)?;
            }
        }
        _ => {
            for c in 0..footage.cameras.len() {
                let tracked = identity_tracks(footage, c, method, params)?;
                for (f, sightings) in tracked.sightings.iter().enumerate() {
                    let pixels: Vec<[f32; 2]> = sightings.iter().map(|s| s.1).collect();
                    let rays = footage.rays(c, &pixels)?;
                    for (&(id, pixel), ray) in sightings.iter().zip(&rays) {
                        let [x, z] = tracked.rest[id];
                        let observation = Observation {
                            feature: Some(feature_id(c, id)),
                            anchor: Anchor::Rest { x, z },
                            target: ray_target(ray),
                        };
                        let seen = Seen {
                            camera: Some(c),
                            pixel,
                        };
                        run.push(f as u32, observation, seen);
                    }
                }
            }
        }
    }
    Ok(run)
}

/// A stable id for feature `id` of camera `c` (cameras apart by 2²⁰ ids).
fn feature_id(c: usize, id: usize) -> u32 {
    ((c as u32) << 20) | id as u32
}

fn ray_target(ray: &Ray) -> Target {
    Target::Ray {
        origin: ray.origin.into(),
        direction: ray.direction.into(),
    }
}

/// A feature of frame 0 followed through the frames.
struct Feature {
    /// Where it was seen last, and when.
    pixel: [f32; 2],
    frame: u32,
    /// (frame, row) of its descriptors a matcher may compare against.
    descriptors: Vec<(u32, usize)>,
}

/// A feature seen in a frame: its index among frame 0's features and its image point.
type Sighting = (usize, [f32; 2]);

/// One camera's frame-0 features followed through the frames.
struct IdentityTracks {
    /// Where each frame-0 feature lay on the ground (world x, z); only features whose ray
    /// meets the ground are followed.
    rest: Vec<[Real; 2]>,
    /// Each followed feature's row among frame 0's features.
    rows: Vec<usize>,
    /// `sightings[frame]`: the features seen there (none at frame 0).
    sightings: Vec<Vec<Sighting>>,
}

/// A candidate sighting: feature, image point, descriptor row in the frame (if any) and
/// match distance (lower is better).
type Candidate = (usize, [f32; 2], Option<usize>, f32);

/// Follows camera `c`'s frame-0 features with an identity-keeping method.
fn identity_tracks(
    footage: &mut Footage,
    c: usize,
    method: Method,
    params: &TrackerParams,
) -> Result<IdentityTracks, TrackingError> {
    let frames = footage.frames;
    let points = footage.features(c, 0)?.points.clone();
    let (mut rest, mut rows) = (Vec::new(), Vec::new());
    let mut features = Vec::new();
    for (row, ray) in footage.rays(c, &points)?.iter().enumerate() {
        if let Some(g) = ray.ground_point() {
            rest.push([g.x, g.z]);
            rows.push(row);
            features.push(Some(Feature {
                pixel: points[row],
                frame: 0,
                descriptors: vec![(0, row)],
            }));
        }
    }
    let mut sightings = vec![Vec::new(); frames as usize];
    for f in 1..frames {
        let mut candidates = match method {
            Method::Lk => lk_candidates(footage, c, f, &features, params)?,
            _ => descriptor_candidates(footage, c, f, &features, method, params)?,
        };
        candidates.sort_by(|a, b| a.3.total_cmp(&b.3));
        let mut taken = vec![false; features.len()];
        let mut seen = Vec::new();
        for (id, pixel, row, _) in candidates {
            let Some(feature) = features[id].as_mut() else {
                continue;
            };
            // A feature unseen for a while may have moved farther, but not arbitrarily far:
            // a long gap would otherwise admit any look-alike in the print.
            let gap = (f - feature.frame).min(2) as f32;
            if taken[id] || distance(&pixel, &feature.pixel) > params.max_motion_px * gap {
                continue;
            }
            taken[id] = true;
            feature.pixel = pixel;
            feature.frame = f;
            if let Some(row) = row {
                match method {
                    Method::FrameToFrame => feature.descriptors = vec![(f, row)],
                    Method::MultiReference => {
                        feature.descriptors.push((f, row));
                        let oldest = f.saturating_sub(params.history);
                        feature.descriptors.retain(|&(g, _)| g == 0 || g > oldest);
                    }
                    _ => {}
                }
            }
            seen.push((id, pixel));
        }
        // Frame-to-frame and Lucas–Kanade trackers follow only what they saw last frame: a
        // feature lost once is lost for good.
        if matches!(method, Method::FrameToFrame | Method::Lk) {
            for (feature, taken) in features.iter_mut().zip(&taken) {
                if !taken {
                    *feature = None;
                }
            }
        }
        seen.sort_by_key(|s| s.0);
        sightings[f as usize] = seen;
    }
    Ok(IdentityTracks {
        rest,
        rows,
        sightings,
    })
}

/// Frame `f`'s features matched against the descriptors the method compares with.
fn descriptor_candidates(
    footage: &mut Footage,
    c: usize,
    f: u32,
    features: &[Option<Feature>],
    method: Method,
    params: &TrackerParams,
) -> Result<Vec<Candidate>, TrackingError> {
    let mut owners = Vec::new();
    let mut rows = Vec::new();
    for (id, feature) in features.iter().enumerate() {
        let Some(feature) = feature else { continue };
        let compared: &[(u32, usize)] = match method {
            Method::Reference => &feature.descriptors[..1],
            _ => &feature.descriptors,
        };
        for &(frame, row) in compared {
            owners.push(id);
            rows.push((frame, row));
        }
    }
    let mut train = Mat::default();
    for &(frame, row) in &rows {
        let descriptors = &footage.features(c, frame)?.descriptors;
        let line = descriptors
            .row(row as i32)
            .context(|| "descriptor row".into())?;
        train
            .push_back(&line)
            .context(|| "collecting descriptors".into())?;
    }
    let current = footage.features(c, f)?;
    let matches = owner_ratio_matches(&current.descriptors, &train, &owners, params.ratio)?;
    Ok(matches
        .into_iter()
        .map(|m| {
            (
                owners[m.train],
                current.points[m.query],
                Some(m.query),
                m.distance,
            )
        })
        .collect())
}

/// Lucas–Kanade flow of the features seen at frame `f − 1` into frame `f`.
fn lk_candidates(
    footage: &mut Footage,
    c: usize,
    f: u32,
    features: &[Option<Feature>],
    params: &TrackerParams,
) -> Result<Vec<Candidate>, TrackingError> {
    let (ids, from): (Vec<usize>, Vec<[f32; 2]>) = features
        .iter()
        .enumerate()
        .filter_map(|(id, feat)| feat.as_ref().map(|feat| (id, feat.pixel)))
        .unzip();
    let flowed = lk_flow(footage, c, f, &from, params)?;
    Ok(ids
        .into_iter()
        .zip(flowed)
        .filter_map(|(id, to)| to.map(|(p, e)| (id, p, None, e)))
        .collect())
}

/// A point's position after optical flow, and its forward–backward error, px.
type Flowed = ([f32; 2], f32);

/// Where Lucas–Kanade flow takes `from` (points of frame `f − 1`) in frame `f`, with the
/// forward–backward error; `None` for points it loses or that fail the check.
fn lk_flow(
    footage: &mut Footage,
    c: usize,
    f: u32,
    from: &[[f32; 2]],
    params: &TrackerParams,
) -> Result<Vec<Option<Flowed>>, TrackingError> {
    if from.is_empty() {
        return Ok(Vec::new());
    }
    let prev = footage.grey(c, f - 1)?.clone();
    let next = footage.grey(c, f)?.clone();
    let start: Vector<Point2f> = from.iter().map(|p| Point2f::new(p[0], p[1])).collect();
    let (forward, ok_forward) = lk(&prev, &next, &start)?;
    let (backward, ok_backward) = lk(&next, &prev, &forward)?;
    Ok((0..from.len())
        .map(|k| {
            let (p, b) = (forward.get(k).ok()?, backward.get(k).ok()?);
            let error = distance(&[b.x, b.y], &from[k]);
            (ok_forward[k] && ok_backward[k] && error <= params.lk_max_error)
                .then_some(([p.x, p.y], error))
        })
        .collect())
}

/// One pyramidal Lucas–Kanade pass: the flowed points and which were found.
fn lk(
    prev: &Mat,
    next: &Mat,
    points: &Vector<Point2f>,
) -> Result<(Vector<Point2f>, Vec<bool>), TrackingError> {
    let ctx = || "Lucas-Kanade optical flow".to_string();
    let mut flowed: Vector<Point2f> = Vector::new();
    let mut status: Vector<u8> = Vector::new();
    let mut error: Vector<f32> = Vector::new();
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 | TermCriteria_Type::EPS as i32,
        30,
        0.01,
    )
    .context(ctx)?;
    video::calc_optical_flow_pyr_lk(
        prev,
        next,
        points,
        &mut flowed,
        &mut status,
        &mut error,
        Size::new(21, 21),
        3,
        criteria,
        0,
        1e-4,
    )
    .context(ctx)?;
    Ok((flowed, status.iter().map(|s| s != 0).collect()))
}

/// 3-D markers: frame-0 features matched across cameras (same descriptor, same place on the
/// ground), each camera's tracked against frame 0, triangulated where two or more see them.
fn markers(
    footage: &mut Footage,
    params: &TrackerParams,
    run: &mut TrackRun,
) -> Result<(), TrackingError> {
    let cameras = footage.cameras.len();
    let mut tracked = Vec::with_capacity(cameras);
    for c in 0..cameras {
        tracked.push(identity_tracks(footage, c, Method::Reference, params)?);
    }
    // Features of frame 0 that are one point of the print: union-find over (camera, feature).
    let offsets: Vec<usize> = tracked
        .iter()
        .scan(0, |n, t| {
            let start = *n;
            *n += t.rest.len();
            Some(start)
        })
        .collect();
    let total: usize = tracked.iter().map(|t| t.rest.len()).sum();
    let mut parent: Vec<usize> = (0..total).collect();
    fn root(parent: &mut [usize], mut k: usize) -> usize {
        while parent[k] != k {
            parent[k] = parent[parent[k]];
            k = parent[k];
        }
        k
    }
    let rests = |t: &IdentityTracks, id: usize| Vec3::new(t.rest[id][0], 0.0, t.rest[id][1]);
    // Across cameras, one point of the print lies at one place on the ground: of the other
    // camera's features near enough there, the most alike is the same point. Position does
    // the disambiguation that the repeating print denies the descriptors.
    let reference: Vec<Mat> = (0..cameras)
        .map(|c| reference_descriptors(footage, c, &tracked[c]))
        .collect::<Result<_, _>>()?;
    for a in 0..cameras {
        for b in a + 1..cameras {
            let (da, db) = (&reference[a], &reference[b]);
            for i in 0..tracked[a].rest.len() {
                let p = rests(&tracked[a], i);
                let near = (0..tracked[b].rest.len())
                    .filter(|&j| (rests(&tracked[b], j) - p).norm() <= params.marker_spread);
                let mut best: Option<(usize, f64)> = None;
                for j in near {
                    let d = core::norm2(
                        &da.row(i as i32).context(|| "descriptor".into())?,
                        &db.row(j as i32).context(|| "descriptor".into())?,
                        core::NORM_L2,
                        &core::no_array(),
                    )
                    .context(|| "comparing descriptors".into())?;
                    if best.is_none_or(|(_, e)| d < e) {
                        best = Some((j, d));
                    }
                }
                if let Some((j, _)) = best {
                    let (ra, rb) = (
                        root(&mut parent, offsets[a] + i),
                        root(&mut parent, offsets[b] + j),
                    );
                    parent[ra] = rb;
                }
            }
        }
    }
    let mut groups: HashMap<usize, Vec<(usize, usize)>> = HashMap::new();
    for c in 0..cameras {
        for id in 0..tracked[c].rest.len() {
            let r = root(&mut parent, offsets[c] + id);
            groups.entry(r).or_default().push((c, id));
        }
    }
    let mut groups: Vec<Vec<(usize, usize)>> = groups
        .into_values()
        .filter(|g| g.iter().any(|m| m.0 != g[0].0))
        .collect();
    groups.sort();
    // Where each group's point lay at frame 0: its anchor, and where its marker starts.
    let group_rests: Vec<Vec3> = groups
        .iter()
        .map(|g| {
            g.iter()
                .map(|&(c, id)| rests(&tracked[c], id))
                .sum::<Vec3>()
                / g.len() as Real
        })
        .collect();
    let mut last: Vec<(Vec3, u32)> = group_rests.iter().map(|&r| (r, 0)).collect();
    for f in 1..footage.frames {
        // Each camera's rays this frame, by feature.
        let mut rays: Vec<HashMap<usize, Ray>> = Vec::with_capacity(cameras);
        for (c, t) in tracked.iter().enumerate() {
            let sightings = &t.sightings[f as usize];
            let pixels: Vec<[f32; 2]> = sightings.iter().map(|s| s.1).collect();
            let cast = footage.rays(c, &pixels)?;
            rays.push(sightings.iter().map(|s| s.0).zip(cast).collect());
        }
        for (g, group) in groups.iter().enumerate() {
            let mut seen: Vec<Ray> = Vec::new();
            let mut cams = Vec::new();
            for &(c, id) in group {
                if let (false, Some(ray)) = (cams.contains(&c), rays[c].get(&id)) {
                    cams.push(c);
                    seen.push(*ray);
                }
            }
            if seen.len() < 2 {
                continue;
            }
            let Some(marker) = triangulate(&seen, params.marker_spread) else {
                continue;
            };
            let (previous, when) = last[g];
            if (marker - previous).norm() > params.max_motion_m * (f - when) as Real {
                continue;
            }
            last[g] = (marker, f);
            let rest = group_rests[g];
            let observation = Observation {
                feature: Some(g as u32),
                anchor: Anchor::Rest {
                    x: rest.x,
                    z: rest.z,
                },
                target: Target::Point {
                    position: marker.into(),
                },
            };
            run.push(
                f,
                observation,
                Seen {
                    camera: None,
                    pixel: [0.0; 2],
                },
            );
        }
    }
    Ok(())
}

/// The frame-0 descriptors of the features `tracked` follows, in its feature order.
fn reference_descriptors(
    footage: &mut Footage,
    c: usize,
    tracked: &IdentityTracks,
) -> Result<Mat, TrackingError> {
    let frame0 = footage.features(c, 0)?;
    stack(tracked.rows.iter().map(|&row| (&frame0.descriptors, row)))
}

/// Uv-less tracking in camera `c`: matches (or flows) between consecutive frames only.
fn uvless(
    footage: &mut Footage,
    c: usize,
    method: Method,
    params: &TrackerParams,
    run: &mut TrackRun,
) -> Result<(), TrackingError> {
    for f in 1..footage.frames {
        let previous = footage.features(c, f - 1)?.points.clone();
        let pairs: Vec<([f32; 2], [f32; 2])> = match method {
            Method::LkUvless => lk_flow(footage, c, f, &previous, params)?
                .into_iter()
                .zip(&previous)
                .filter_map(|(to, from)| to.map(|(p, _)| (*from, p)))
                .filter(|(a, b)| distance(a, b) <= params.max_motion_px)
                .collect(),
            _ => {
                let before = footage.features(c, f - 1)?.descriptors.clone();
                let now = footage.features(c, f)?;
                let mut matches = ratio_matches(&now.descriptors, &before, params.ratio)?;
                matches.sort_by(|a, b| a.distance.total_cmp(&b.distance));
                let mut used = vec![false; previous.len()];
                let mut pairs = Vec::new();
                for m in matches {
                    let (from, to) = (previous[m.train], now.points[m.query]);
                    if !used[m.train] && distance(&from, &to) <= params.max_motion_px {
                        used[m.train] = true;
                        pairs.push((from, to));
                    }
                }
                pairs
            }
        };
        let from: Vec<[f32; 2]> = pairs.iter().map(|p| p.0).collect();
        let to: Vec<[f32; 2]> = pairs.iter().map(|p| p.1).collect();
        let (rays_from, rays_to) = (footage.rays(c, &from)?, footage.rays(c, &to)?);
        for ((a, b), pixel) in rays_from.iter().zip(&rays_to).zip(to) {
            let observation = Observation {
                feature: None,
                anchor: Anchor::PreviousRay {
                    origin: a.origin.into(),
                    direction: a.direction.into(),
                },
                target: ray_target(b),
            };
            run.push(
                f,
                observation,
                Seen {
                    camera: Some(c),
                    pixel,
                },
            );
        }
    }
    Ok(())
}

fn distance(a: &[f32; 2], b: &[f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}
