//! The fit's types on the wire: trials, their outcomes and the inner settings.

use std::sync::Arc;

use clothfit_cloth::dynamics::ClothState;
use clothfit_cloth::math::Vec3;
use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::scene::Scene;
use clothfit_proto::{self as pb, content_id, finite, frames_of, required, ConversionError};

use crate::fit::{
    simulated_scene, Chains, FrameStep, Guide, InnerConfig, StepValue, Trial, TrialOutcome,
};

pub fn inner_settings(c: &InnerConfig) -> pb::InnerSettings {
    pb::InnerSettings {
        radius: c.radius,
        initial_step: c.initial_step,
        adaptive_step: Some(c.adaptive_step),
        tolerance: c.tolerance,
        max_evaluations: c.max_evaluations,
        warm_start: c.warm_start,
        smoothness: c.smoothness,
        lookahead: c.lookahead,
        guided_step: Some(c.guided_step),
        wave: c.wave.map(|w| u32::try_from(w).unwrap_or(u32::MAX)),
        cache: Some(c.cache),
    }
}

pub fn inner_config(s: &pb::InnerSettings) -> Result<InnerConfig, ConversionError> {
    if s.max_evaluations == 0 {
        return Err(ConversionError::new("max_evaluations", "must be >= 1"));
    }
    Ok(InnerConfig {
        radius: positive(s.radius, "radius")?,
        initial_step: positive(s.initial_step, "initial_step")?,
        adaptive_step: s.adaptive_step.unwrap_or(false),
        guided_step: match s.guided_step {
            Some(g) => positive(g, "guided_step")?,
            None => positive(s.initial_step, "initial_step")?,
        },
        tolerance: positive(s.tolerance, "tolerance")?,
        max_evaluations: s.max_evaluations,
        wave: match s.wave {
            Some(0) => return Err(ConversionError::new("wave", "must be >= 1")),
            w => w.map(|w| w as usize),
        },
        warm_start: s.warm_start,
        smoothness: non_negative(s.smoothness, "smoothness")?,
        lookahead: non_negative(s.lookahead, "lookahead")?,
        cache: s.cache.unwrap_or(true),
        // The memo is the coordinator's (`FrameSteps::memo`); a worker has none.
        memo: true,
    })
}

/// `v` when it is finite and above 0, else an error naming `field`.
fn positive(v: f64, field: &str) -> Result<f64, ConversionError> {
    finite(v, field).and_then(|v| {
        if v > 0.0 {
            Ok(v)
        } else {
            Err(ConversionError::new(field, format!("must be > 0, got {v}")))
        }
    })
}

/// `v` when it is finite and at least 0, else an error naming `field`.
pub fn non_negative(v: f64, field: &str) -> Result<f64, ConversionError> {
    finite(v, field).and_then(|v| {
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(ConversionError::new(
                field,
                format!("must be >= 0, got {v}"),
            ))
        }
    })
}

pub fn candidate(id: u64, t: &Trial) -> pb::Candidate {
    pb::Candidate {
        id,
        fabric: Some(pb::Fabric::from(&t.fabric)),
        pose: Some(pb::Pose::from(&t.pose)),
        frames: t.frames,
        abandon_above: t.abandon_above,
        step: None,
        guide: t
            .guide
            .iter()
            .flat_map(|g| g.iter().flatten())
            .map(pb::Vec3::from)
            .collect(),
        lookahead: t.lookahead,
        coarse: t.coarse,
        tolerance: t.tolerance,
        smoothness: t.smoothness,
        chains: t.chains.as_ref().map(|c| pb::Chains {
            lookaheads: c.lookaheads.clone(),
            lost_error: c.lost_error,
        }),
        untracked: t.untracked,
        unprinted: t.unprinted,
    }
}

/// A candidate's `chains`: at least one weight, each finite and ≥ 0, and a finite lost
/// error above 0.
fn chains(c: &pb::Candidate) -> Result<Option<Chains>, ConversionError> {
    let Some(chains) = &c.chains else {
        return Ok(None);
    };
    if chains.lookaheads.is_empty() {
        return Err(ConversionError::new(
            "chains.lookaheads",
            "must list at least one weight",
        ));
    }
    let lookaheads = chains
        .lookaheads
        .iter()
        .enumerate()
        .map(|(i, &w)| non_negative(w, &format!("chains.lookaheads[{i}]")))
        .collect::<Result<_, _>>()?;
    Ok(Some(Chains {
        lookaheads,
        lost_error: positive(chains.lost_error, "chains.lost_error")?,
    }))
}

/// A candidate's `coarse`, at least 2 when set.
fn coarse(c: &pb::Candidate) -> Result<Option<u32>, ConversionError> {
    match c.coarse {
        Some(side) if side < 2 => Err(ConversionError::new(
            "coarse",
            format!("must be >= 2, got {side}"),
        )),
        other => Ok(other),
    }
}

/// A candidate as a trial of `scene`.
pub fn trial(c: &pb::Candidate, scene: &Scene) -> Result<Trial, ConversionError> {
    let scene_frames = scene.frames;
    let fabric =
        Fabric::try_from(required(&c.fabric, "fabric")?).map_err(|e| e.within("fabric"))?;
    let pose = Pose::try_from(required(&c.pose, "pose")?).map_err(|e| e.within("pose"))?;
    if c.frames == 0 || c.frames > scene_frames {
        return Err(ConversionError::new(
            "frames",
            format!("must be in 1..={scene_frames}, got {}", c.frames),
        ));
    }
    let abandon_above = match c.abandon_above {
        Some(b) if b.is_nan() => return Err(ConversionError::new("abandon_above", "is NaN")),
        other => other,
    };
    let lookahead = c
        .lookahead
        .map(|w| non_negative(w, "lookahead"))
        .transpose()?;
    let tolerance = c.tolerance.map(|t| positive(t, "tolerance")).transpose()?;
    let smoothness = c
        .smoothness
        .map(|w| non_negative(w, "smoothness"))
        .transpose()?;
    Ok(Trial {
        fabric,
        pose,
        frames: c.frames,
        abandon_above,
        guide: guide(&c.guide, scene.driven.len(), c.frames)?.map(Arc::new),
        lookahead,
        tolerance,
        smoothness,
        coarse: coarse(c)?,
        chains: chains(c)?,
        untracked: c.untracked,
        unprinted: c.unprinted,
    })
}

/// A candidate's guide as driven positions per frame: whole frames of `points` driven points,
/// at most `frames` of them, every coordinate finite; `None` when empty.
fn guide(
    values: &[pb::Vec3],
    points: usize,
    frames: u32,
) -> Result<Option<Guide>, ConversionError> {
    if values.is_empty() {
        return Ok(None);
    }
    if points == 0
        || !values.len().is_multiple_of(points)
        || values.len() / points > frames as usize
    {
        return Err(ConversionError::new(
            "guide",
            format!(
                "has {} points: must be whole frames of {points} driven points, at most {frames} frames",
                values.len()
            ),
        ));
    }
    let points_here = values
        .iter()
        .enumerate()
        .map(|(k, v)| Vec3::try_from(v).map_err(|e| e.within(&format!("guide[{k}]"))))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Some(frames_of(&points_here, points)))
}

pub fn candidate_result(id: u64, o: &TrialOutcome) -> pb::CandidateResult {
    let status = if o.failure.is_some() {
        pb::CandidateStatus::Failed
    } else if o.abandoned_at.is_some() {
        pb::CandidateStatus::Abandoned
    } else {
        pb::CandidateStatus::Complete
    };
    pb::CandidateResult {
        id,
        status: status as i32,
        total_error: o.total_error,
        frame_errors: o.frame_errors.clone(),
        driven: o.driven.iter().flatten().map(pb::Vec3::from).collect(),
        simulations: o.evaluations,
        abandoned_at: o.abandoned_at.unwrap_or(0),
        failure: o.failure.clone().unwrap_or_default(),
        seconds: 0.0,
        step: None,
    }
}

/// A worker's result as a trial outcome, checked against the candidate it answers: a result
/// that could not have come from it is an error, not an outcome.
pub fn trial_outcome(
    r: &pb::CandidateResult,
    driven_points: usize,
) -> Result<TrialOutcome, ConversionError> {
    let status = status_of(r)?;
    if status == pb::CandidateStatus::Failed {
        return Ok(TrialOutcome {
            evaluations: r.simulations,
            ..TrialOutcome::failed(failure_reason(r))
        });
    }
    if status == pb::CandidateStatus::Unspecified {
        return Err(ConversionError::new("status", "is unspecified"));
    }
    if r.total_error.is_nan() || r.frame_errors.iter().any(|e| e.is_nan()) {
        return Err(ConversionError::new("total_error", "is NaN"));
    }
    let frames = r.frame_errors.len();
    if frames == 0 || r.driven.len() != frames * driven_points {
        return Err(ConversionError::new(
            "driven",
            format!(
                "has {} points for {frames} frames of {driven_points} driven points",
                r.driven.len()
            ),
        ));
    }
    let points = r
        .driven
        .iter()
        .enumerate()
        .map(|(k, v)| Vec3::try_from(v).map_err(|e| e.within(&format!("driven[{k}]"))))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(TrialOutcome {
        total_error: r.total_error,
        frame_errors: r.frame_errors.clone(),
        driven: if driven_points == 0 {
            vec![Vec::new(); frames]
        } else {
            frames_of(&points, driven_points)
        },
        evaluations: r.simulations,
        abandoned_at: (status == pb::CandidateStatus::Abandoned).then_some(r.abandoned_at),
        failure: None,
    })
}

/// A result's status, or an error when it is not one the API knows.
fn status_of(r: &pb::CandidateResult) -> Result<pb::CandidateStatus, ConversionError> {
    pb::CandidateStatus::try_from(r.status)
        .map_err(|_| ConversionError::new("status", format!("unknown value {}", r.status)))
}

/// Why a worker says a candidate failed.
fn failure_reason(r: &pb::CandidateResult) -> String {
    if r.failure.is_empty() {
        "the worker gave no reason".to_string()
    } else {
        r.failure.clone()
    }
}

/// The fixed key of a trial in a job's checkpoint: every bit of what it depends on.
pub fn trial_key(t: &Trial) -> String {
    let f = &t.fabric;
    let bits = [
        f.density,
        f.stretch,
        f.shear,
        f.bend,
        f.damping,
        f.friction,
        f.drag,
        t.pose.origin[0],
        t.pose.origin[1],
        t.pose.origin[2],
        t.pose.yaw_deg,
    ];
    let mut key: String = bits
        .iter()
        .map(|v| format!("{:016x}", v.to_bits()))
        .collect();
    key.push_str(&format!(
        "-{}-{}",
        t.frames,
        t.abandon_above
            .map_or("none".into(), |b| format!("{:016x}", b.to_bits()))
    ));
    if t.guide.is_some() {
        let guide = pb::Candidate {
            guide: candidate(0, t).guide,
            ..Default::default()
        };
        key.push_str(&format!("-{}", content_id(&guide)));
    }
    // Appended only when set, so that the keys of trials without them stay as they were.
    if let Some(w) = t.lookahead {
        key.push_str(&format!("-w{:016x}", w.to_bits()));
    }
    if let Some(side) = t.coarse {
        key.push_str(&format!("-c{side}"));
    }
    if t.untracked {
        key.push_str("-u");
    }
    if t.unprinted {
        key.push_str("-p");
    }
    if let Some(tolerance) = t.tolerance {
        key.push_str(&format!("-t{:016x}", tolerance.to_bits()));
    }
    if let Some(w) = t.smoothness {
        key.push_str(&format!("-s{:016x}", w.to_bits()));
    }
    if let Some(chains) = &t.chains {
        for w in &chains.lookaheads {
            key.push_str(&format!("-r{:016x}", w.to_bits()));
        }
        key.push_str(&format!("-l{:016x}", chains.lost_error.to_bits()));
    }
    key
}

/// A frame step of the inner fit of `fabric` from `pose` (on the scene coarsened to
/// `coarse`, when set; without its tracks when `untracked`, without its print when
/// `unprinted`) as a candidate, its start state inline (the pool leaves it out for a worker
/// that holds it).
pub fn step_candidate(
    id: u64,
    fabric: &pb::Fabric,
    pose: &pb::Pose,
    coarse: Option<u32>,
    (untracked, unprinted): (bool, bool),
    step: &FrameStep,
) -> pb::Candidate {
    let state = pb::ClothState::from(&step.start.state);
    let state_id = step.start.id.get_or_init(|| content_id(&state)).clone();
    pb::Candidate {
        id,
        fabric: Some(*fabric),
        pose: Some(*pose),
        frames: step.frame + 1,
        abandon_above: None,
        guide: Vec::new(),
        lookahead: None,
        coarse,
        tolerance: None,
        smoothness: None,
        chains: None,
        untracked,
        unprinted,
        step: Some(pb::FrameStep {
            frame: step.frame,
            state_id,
            state: Some(state),
            targets: vec3s(&step.targets),
            lookahead: step.lookahead.as_deref().map(vec3s).unwrap_or_default(),
            keep_state: step.keep_state,
            lookahead_bound: step.lookahead_bound,
        }),
    }
}

/// A frame step as a worker receives it, checked against its scene.
#[derive(Clone, Debug, PartialEq)]
pub struct StepInput {
    pub fabric: Fabric,
    pub pose: Pose,
    /// The fit's `Trial::coarse`: the step simulates the scene coarsened to it.
    pub coarse: Option<u32>,
    /// The fit's `Trial::untracked`: the step simulates without the scene's tracks.
    pub untracked: bool,
    /// The fit's `Trial::unprinted`: the step scores without the scene's print.
    pub unprinted: bool,
    /// Particles of the cloth the step simulates, which its start state must have.
    pub particles: usize,
    pub frame: u32,
    pub state_id: String,
    /// The start state when it came inline (its id checked).
    pub state: Option<ClothState>,
    pub targets: Vec<Vec3>,
    pub lookahead: Option<Vec<Vec3>>,
    pub lookahead_bound: Option<f64>,
    pub keep_state: bool,
}

/// The frame step a candidate carries, checked against `scene`.
pub fn step_input(c: &pb::Candidate, scene: &Scene) -> Result<StepInput, ConversionError> {
    let fabric =
        Fabric::try_from(required(&c.fabric, "fabric")?).map_err(|e| e.within("fabric"))?;
    let pose = Pose::try_from(required(&c.pose, "pose")?).map_err(|e| e.within("pose"))?;
    let step = required(&c.step, "step")?;
    let coarse = coarse(c)?;
    let particles = simulated_scene(scene, coarse).grid.len();
    let within = |e: ConversionError| e.within("step");
    let last = if step.lookahead.is_empty() {
        scene.frames
    } else {
        scene.frames - 1
    };
    if step.frame == 0 || step.frame >= last {
        return Err(within(ConversionError::new(
            "frame",
            format!(
                "must be in 1..{last} (the scene has {} frames{}), got {}",
                scene.frames,
                if step.lookahead.is_empty() {
                    ""
                } else {
                    " and a look-ahead needs the next"
                },
                step.frame
            ),
        )));
    }
    let driven = scene.driven.len();
    let points = |values: &[pb::Vec3], field: &str| {
        if values.len() != driven {
            return Err(ConversionError::new(
                field,
                format!(
                    "has {} points, the scene has {driven} driven points",
                    values.len()
                ),
            ));
        }
        values
            .iter()
            .enumerate()
            .map(|(k, v)| Vec3::try_from(v).map_err(|e| e.within(&format!("{field}[{k}]"))))
            .collect::<Result<Vec<_>, _>>()
    };
    let targets = points(&step.targets, "targets").map_err(within)?;
    let lookahead = if step.lookahead.is_empty() {
        None
    } else {
        Some(points(&step.lookahead, "lookahead").map_err(within)?)
    };
    if step.lookahead_bound.is_some_and(f64::is_nan) {
        return Err(within(ConversionError::new("lookahead_bound", "is NaN")));
    }
    if step.state_id.is_empty() {
        return Err(within(ConversionError::new("state_id", "is empty")));
    }
    let state = match &step.state {
        Some(wire) => {
            let state = wire
                .to_core(particles)
                .map_err(|e| within(e.within("state")))?;
            if content_id(wire) != step.state_id {
                return Err(within(ConversionError::new(
                    "state",
                    "does not hash to state_id",
                )));
            }
            Some(state)
        }
        None => None,
    };
    Ok(StepInput {
        fabric,
        pose,
        coarse,
        untracked: c.untracked,
        unprinted: c.unprinted,
        particles,
        frame: step.frame,
        state_id: step.state_id.clone(),
        state,
        targets,
        lookahead,
        lookahead_bound: step.lookahead_bound,
        keep_state: step.keep_state,
    })
}

/// A step's value as the worker's answer; a step that could not be simulated is a FAILED
/// result with the reason. A kept state travels in its wire form, with its id (`value`'s
/// `reached` is not read).
pub fn step_result(
    id: u64,
    value: Result<(StepValue, Option<(String, pb::ClothState)>), String>,
) -> pb::CandidateResult {
    let mut result = pb::CandidateResult {
        id,
        simulations: 1,
        ..pb::CandidateResult::default()
    };
    match value {
        Ok((value, kept)) => {
            result.status = pb::CandidateStatus::Complete as i32;
            result.total_error = value.error;
            result.simulations += u64::from(value.lookahead_error.is_some());
            let (state_id, state) = kept.map_or((String::new(), None), |(id, s)| (id, Some(s)));
            result.step = Some(pb::FrameStepResult {
                error: value.error,
                lookahead_error: value.lookahead_error,
                state,
                state_id,
            });
        }
        Err(reason) => {
            result.status = pb::CandidateStatus::Failed as i32;
            result.total_error = f64::INFINITY;
            result.failure = reason;
        }
    }
    result
}

/// A worker's answer to a frame step, checked: `Ok(Err(reason))` is a step the worker could
/// not simulate, `Err` an answer that could not have come from the step.
pub fn step_value(
    r: &pb::CandidateResult,
    particles: usize,
    keep_state: bool,
) -> Result<Result<StepValue, String>, ConversionError> {
    match status_of(r)? {
        pb::CandidateStatus::Failed => return Ok(Err(failure_reason(r))),
        pb::CandidateStatus::Complete => {}
        other => {
            return Err(ConversionError::new(
                "status",
                format!("{} is not an answer to a step", other.as_str_name()),
            ))
        }
    }
    let step = required(&r.step, "step")?;
    let not_nan = |v: f64, field: &str| {
        if v.is_nan() {
            Err(ConversionError::new(field, "is NaN").within("step"))
        } else {
            Ok(v)
        }
    };
    let error = not_nan(step.error, "error")?;
    let lookahead_error = step
        .lookahead_error
        .map(|e| not_nan(e, "lookahead_error"))
        .transpose()?;
    let reached = if keep_state {
        let state = required(&step.state, "state").map_err(|e| e.within("step"))?;
        Some(
            state
                .to_core(particles)
                .map_err(|e| e.within("step.state"))?,
        )
    } else {
        None
    };
    Ok(Ok(StepValue::ran(error, lookahead_error, reached)))
}

pub fn vec3s(points: &[Vec3]) -> Vec<pb::Vec3> {
    points.iter().map(pb::Vec3::from).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::StartState;

    /// Inner settings cross the wire unchanged, and settings from before a field existed
    /// read as its default.
    #[test]
    fn inner_settings_round_trip() {
        let configs = [
            InnerConfig::default(),
            InnerConfig {
                cache: false,
                tolerance: 0.004,
                wave: None,
                adaptive_step: true,
                ..InnerConfig::default()
            },
        ];
        for c in configs {
            assert_eq!(inner_config(&inner_settings(&c)).expect("valid"), c);
        }
        let older = pb::InnerSettings {
            cache: None,
            ..inner_settings(&InnerConfig::default())
        };
        assert!(inner_config(&older).expect("valid").cache);
    }

    /// A trial's own frame tolerance and smoothness cross the wire, key its results apart from
    /// the same trial's at the settings' values, and are rejected unless finite and above 0
    /// (the tolerance) or at least 0 (the smoothness).
    #[test]
    fn a_trials_tolerance_and_smoothness_round_trip_and_are_checked() {
        let scene = crate::fit::small_lift_corner(5).scene;
        let plain = Trial::new(scene.fabric, Default::default(), 5);
        let coarse = Trial {
            tolerance: Some(0.004),
            ..plain.clone()
        };
        let smooth = Trial {
            smoothness: Some(0.0),
            ..plain.clone()
        };
        for t in [&plain, &coarse, &smooth] {
            assert_eq!(trial(&candidate(1, t), &scene).expect("valid"), *t);
        }
        assert_ne!(trial_key(&plain), trial_key(&coarse));
        assert_ne!(trial_key(&plain), trial_key(&smooth));
        for bad in [0.0, -0.001, f64::NAN, f64::INFINITY] {
            let c = pb::Candidate {
                tolerance: Some(bad),
                ..candidate(1, &plain)
            };
            let e = trial(&c, &scene).expect_err("rejected");
            assert!(e.to_string().contains("tolerance"), "{bad}: {e}");
        }
        for bad in [-0.001, f64::NAN, f64::INFINITY] {
            let c = pb::Candidate {
                smoothness: Some(bad),
                ..candidate(1, &plain)
            };
            let e = trial(&c, &scene).expect_err("rejected");
            assert!(e.to_string().contains("smoothness"), "{bad}: {e}");
        }
    }

    /// A trial's `untracked` and `unprinted` cross the wire, in a whole trial and in each of
    /// its frame steps, and key its results apart from the same trial's with the tracks and
    /// the print.
    #[test]
    fn a_trials_untracked_and_unprinted_round_trip_in_trials_and_steps() {
        let scene = crate::fit::small_lift_corner(5).scene;
        let tracked = Trial::new(scene.fabric, Default::default(), 5);
        let untracked = Trial {
            untracked: true,
            ..tracked.clone()
        };
        let unprinted = Trial {
            unprinted: true,
            ..tracked.clone()
        };
        for t in [&tracked, &untracked, &unprinted] {
            assert_eq!(trial(&candidate(1, t), &scene).expect("valid"), *t);
        }
        let keys = [&tracked, &untracked, &unprinted].map(trial_key);
        assert!(keys[0] != keys[1] && keys[0] != keys[2] && keys[1] != keys[2]);
        let step = FrameStep {
            frame: 1,
            start: StartState::new(ClothState::at_rest(
                scene.grid.flat_positions(&Default::default()),
            )),
            targets: vec![Vec3::new(0.0, 0.1, 0.0)],
            lookahead: None,
            lookahead_bound: None,
            keep_state: false,
        };
        let (fabric, pose) = (
            pb::Fabric::from(&scene.fabric),
            pb::Pose::from(&Pose::default()),
        );
        for flags in [(false, false), (true, false), (false, true)] {
            let c = step_candidate(1, &fabric, &pose, None, flags, &step);
            let input = step_input(&c, &scene).expect("valid");
            assert_eq!((input.untracked, input.unprinted), flags);
        }
    }

    /// A trial's chains cross the wire, key its results apart (weights and order included),
    /// and are rejected without a weight, with a negative or non-finite weight, or with a
    /// lost error that is not finite and above 0.
    #[test]
    fn a_trials_chains_round_trip_and_are_checked() {
        let scene = crate::fit::small_lift_corner(5).scene;
        let plain = Trial::new(scene.fabric, Default::default(), 5);
        let chained = |lookaheads: &[f64]| Trial {
            chains: Some(Chains {
                lookaheads: lookaheads.to_vec(),
                lost_error: 0.05,
            }),
            ..plain.clone()
        };
        let (forward, backward) = (chained(&[0.5, 2.0]), chained(&[2.0, 0.5]));
        for t in [&plain, &forward] {
            assert_eq!(trial(&candidate(1, t), &scene).expect("valid"), *t);
        }
        assert_ne!(trial_key(&plain), trial_key(&forward));
        assert_ne!(trial_key(&forward), trial_key(&backward));
        let with = |lookaheads: Vec<f64>, lost_error| pb::Candidate {
            chains: Some(pb::Chains {
                lookaheads,
                lost_error,
            }),
            ..candidate(1, &plain)
        };
        let bad = [
            (with(vec![], 0.05), "chains.lookaheads"),
            (with(vec![0.5, -1.0], 0.05), "chains.lookaheads[1]"),
            (with(vec![f64::NAN], 0.05), "chains.lookaheads[0]"),
            (with(vec![0.5], 0.0), "chains.lost_error"),
            (with(vec![0.5], f64::INFINITY), "chains.lost_error"),
        ];
        for (c, field) in bad {
            let e = trial(&c, &scene).expect_err("rejected");
            assert!(e.to_string().contains(field), "{field}: {e}");
        }
    }
}
