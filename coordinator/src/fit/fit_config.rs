use crate::apps::AppsConfig;

/// Default [`FitConfig::lookaheads`].
const DEFAULT_LOOKAHEADS: [f64; 4] = [0.5, 1.0, 2.0, 3.0];
/// Default [`FitConfig::result_smoothness`].
const DEFAULT_RESULT_SMOOTHNESS: [f64; 2] = [0.0, 10.0];

/// Settings of the two-layer fit. Plain data with defaults that suit the lift-corner scenes.
#[derive(Clone, Debug, PartialEq)]
pub struct FitConfig {
    /// Threads evaluating outer candidates (each outer evaluation runs a whole inner fit).
    /// Default 2.
    pub threads: usize,
    /// The outer search over the free fabric parameters. Default: step tolerance 0.02 of each
    /// (log) range, at most 40 evaluations, deterministic.
    pub outer: AppsConfig,
    /// The inner, per-frame search over the driven points.
    pub inner: InnerConfig,
    /// Stop an outer evaluation once its partial error exceeds the best complete one. Default on.
    pub early_abandon: bool,
    /// Fit only the first `frames` frames (all when `None`).
    pub frames: Option<u32>,
    /// Start the frame searches of every outer candidate of a stage at one driven motion, the
    /// stage's *guide*, with the shorter `InnerConfig::guided_step`: the hand moved the same
    /// way whatever the fabric, so another fabric's fitted motion is a closer start than one
    /// predicted from the last frames. The first stage's guide is a pilot inner fit of the
    /// start fabric; a later stage's is the last stage's best fabric's fit over every frame;
    /// either only as far as that fit follows the cloth (see [`Continuation::lost_error`]).
    /// One guide for the whole stage, not the incumbent's motion: each fit from a guide
    /// improves on it, so candidates guided by ever better motions would win by the order
    /// in which they ran. Default on.
    pub guide: bool,
    /// Fit the fabric to a growing prefix of the frames instead of to all of them at once.
    /// Default on; `None` runs one outer search over every frame.
    pub continuation: Option<Continuation>,
    /// Look-ahead weights of the inner fit that gives the result (the best fabric's fit
    /// over every frame, and each stage's): one fit per weight, run at once, the one with the
    /// lowest total error kept. A stage that covers every frame already has its search's
    /// best fit, at `InnerConfig::lookahead`, which competes too. Default 0.5, 1, 2, 3;
    /// empty: `InnerConfig::lookahead` alone.
    pub lookaheads: Vec<f64>,
    /// The smoothness weights of the fits over every frame, each run with every weight of
    /// `lookaheads`, the fit with the lowest error kept; empty: `InnerConfig::smoothness`
    /// alone. The penalty helps some clips' fits follow the cloth and costs others theirs,
    /// and the lowest error tells which (see the README). Default 0 and 10.
    pub result_smoothness: Vec<f64>,
    /// The outer search (its candidates, pilot and each stage's fits) simulates the cloth
    /// with at most this many particles along a side ([`Trial::coarse`]); the fits over
    /// every frame that give the result, and their look-aheads, use the scene's grid, from
    /// the search's best motion. Fabric parameters are resolution independent, so a coarse
    /// cloth ranks fabrics nearly as the scene's does at a fraction of the cost; which
    /// fabric wins is still chaotic in it (see the README). Default `None`: the scene's grid
    /// throughout.
    ///
    /// [`Trial::coarse`]: super::Trial::coarse
    pub search_resolution: Option<u32>,
    /// Step tolerance, m, of the frame searches of the outer search's trials (the pose
    /// trials, the pilot and the fabric candidates), when not `InnerConfig::tolerance`; the
    /// fits over every frame, which give the result and choose the next stage, keep
    /// `InnerConfig::tolerance`. A candidate only has to rank fabrics, which a coarser motion
    /// does nearly as well for fewer trials. Default `None`.
    pub search_tolerance: Option<f64>,
    /// Smoothness weight of the frame searches of the outer search's trials, when not
    /// `InnerConfig::smoothness`; the fits over every frame follow `result_smoothness`. A
    /// penalty that keeps a driven point on a smooth path helps the fits that give the result
    /// follow the cloth, but in the search it also moves which fabric ranks best (see the
    /// README). Default `None`.
    pub search_smoothness: Option<f64>,
    /// Run the fits over every frame (one per weight of `lookaheads`) side by side, frame by
    /// frame, and after each frame let a fit that lost the cloth (frame error above
    /// [`FitConfig::lost_error`]) go on from the best of those that follow it
    /// ([`Trial::chains`]). The same simulations per frame as separate fits, but a lost fit
    /// no longer runs on lost. Default off.
    ///
    /// [`Trial::chains`]: super::Trial::chains
    pub rescue: bool,
    /// Run the outer search's trials (the pose trials, the pilot and the fabric candidates)
    /// without the scene's tracks ([`Trial::untracked`]), so that fabrics are ranked by the
    /// silhouettes alone, while the fits over every frame, which give the result, are pulled
    /// by them. Pulled everywhere, the search ranks fabrics by the silhouettes of a cloth the
    /// tracks also shape, and may walk to a stiff fabric the pull holds in place (see the
    /// README). Default off; no effect on a scene without tracks.
    ///
    /// [`Trial::untracked`]: super::Trial::untracked
    pub untracked_search: bool,
    /// Score the trials that rank fabrics (pose trials, pilot, candidates) with the scene's
    /// print too. Off, they score the silhouettes alone ([`Trial::unprinted`]) and the fits
    /// over every frame, which give the result, score the print: scored everywhere, the
    /// default full fit walked to stretch +97.6 % (README, "The print in the fit error"), and
    /// the ranking trials skip the print's rendering. Default off; no effect on a scene
    /// without a print.
    ///
    /// [`Trial::unprinted`]: super::Trial::unprinted
    pub print_search: bool,
}

/// Continuation over frames: the outer search first fits the fabric to the first
/// `first_frames` frames; the best fabric's inner fit then runs over every frame, and while
/// it follows the cloth (frame error at most `lost_error`) well past the last stage, a
/// further stage fits the frames it follows, from the last stage's best with half its steps.
#[derive(Clone, Debug, PartialEq)]
pub struct Continuation {
    /// Frames of the first stage. Default 40: the lift-corner scene's lift and first swing.
    pub first_frames: u32,
    /// A frame whose fit error (Σ fit cameras of normalised XOR) is above this is lost.
    /// Default 0.05: about 2.5 % of each of two fit cameras' silhouettes.
    pub lost_error: f64,
    /// A new stage must cover at least this factor of the last stage's frames. Default 1.25.
    pub growth: f64,
}

impl Continuation {
    /// The frames of the stage after one of `stage_frames` frames, given the per-frame
    /// errors of its best fabric over the whole scene; `None` when it would add too little.
    /// A next stage is always longer, so the stages end whatever `growth` is.
    pub fn next_stage(&self, stage_frames: u32, frame_errors: &[f64]) -> Option<u32> {
        let followed = followed_frames(frame_errors, self.lost_error) as u32;
        let grows = f64::from(followed) >= self.growth * f64::from(stage_frames);
        (grows && followed > stage_frames).then_some(followed)
    }
}

/// How many frames from the first a fit with these errors follows: up to the first whose error
/// is above `lost_error` (or NaN).
pub fn followed_frames(frame_errors: &[f64], lost_error: f64) -> usize {
    frame_errors
        .iter()
        .position(|e| e.is_nan() || *e > lost_error)
        .unwrap_or(frame_errors.len())
}

impl FitConfig {
    /// The look-ahead weights of the fits over every frame: `lookaheads`, or the frame
    /// searches' own weight when there are none.
    pub fn final_lookaheads(&self) -> Vec<f64> {
        if self.lookaheads.is_empty() {
            vec![self.inner.lookahead]
        } else {
            self.lookaheads.clone()
        }
    }

    /// The smoothness weights of the fits over every frame: `result_smoothness`, or the frame
    /// searches' own weight when there are none.
    pub fn final_smoothness(&self) -> Vec<f64> {
        if self.result_smoothness.is_empty() {
            vec![self.inner.smoothness]
        } else {
            self.result_smoothness.clone()
        }
    }

    /// The frame error above which a fit has lost the cloth: the continuation's, or its
    /// default without continuation.
    pub fn lost_error(&self) -> f64 {
        self.continuation
            .as_ref()
            .map_or(Continuation::default().lost_error, |c| c.lost_error)
    }
}

impl Default for Continuation {
    fn default() -> Self {
        Continuation {
            first_frames: 40,
            lost_error: 0.05,
            growth: 1.25,
        }
    }
}

/// Settings of the per-frame search.
#[derive(Clone, Debug, PartialEq)]
pub struct InnerConfig {
    /// Half-width of the search box around the predicted driven position, m. Default 0.25.
    pub radius: f64,
    /// First step, m. Default 0.015: the motion's prediction is usually this close.
    pub initial_step: f64,
    /// Start each frame's search with twice the step by which the last frame's search
    /// corrected its prediction (at least twice the tolerance, at most `initial_step`), so
    /// that a well-predicted motion skips the coarse steps. Default off: it saved a quarter of
    /// the time of an inner fit over the lift-corner clip, but in a short fit with a small
    /// budget it left the outer search at its start value (see the README).
    pub adaptive_step: bool,
    /// First step, m, of a frame whose search starts from a guide (see [`FitConfig::guide`]).
    /// Default 0.005.
    pub guided_step: f64,
    /// Step tolerance, m: the search stops below it. Default 0.002 (under a pixel at 2 m).
    pub tolerance: f64,
    /// Most simulations per frame. Default 300.
    pub max_evaluations: u64,
    /// Trials per wave of a frame's search; `None`: one per direction (six per driven point).
    /// Default 2: a success moves the best point, which makes the rest of its wave redundant,
    /// so the shorter the wave, the fewer trials are wasted (14–19 % fewer simulations than
    /// six in the true fabric's fits of the lift-corner clip). A fixed number, not the worker
    /// count, so that the fit does not depend on how many workers there are.
    pub wave: Option<usize>,
    /// Predict each frame's driven positions from the last two frames' motion (constant
    /// velocity) instead of from where they are. Default on.
    pub warm_start: bool,
    /// Weight of the driven points' squared acceleration (m² per frame⁴) added to a frame's
    /// error during its search. Default 0 (off).
    pub smoothness: f64,
    /// Weight of the next frame's error, reached at constant velocity, added to a frame's
    /// error during its search; doubles the simulations but keeps the search from buying a
    /// good fit now with momentum that ruins the next frames. Default 0.5.
    pub lookahead: f64,
    /// Answer a frame search's trial at a point it tried before from its cache
    /// ([`AppsConfig::cache`]). Default on.
    pub cache: bool,
    /// Answer a frame step another trial of the same fabric ran from the runner's memo of
    /// steps ([`super::StepMemo`]): the fit is the same to the bit, with fewer simulations.
    /// Only with `cache` on. Default on.
    pub memo: bool,
}

impl Default for InnerConfig {
    fn default() -> Self {
        InnerConfig {
            radius: 0.25,
            initial_step: 0.015,
            adaptive_step: false,
            guided_step: 0.005,
            tolerance: 0.002,
            max_evaluations: 300,
            wave: Some(2),
            warm_start: true,
            smoothness: 0.0,
            lookahead: 0.5,
            cache: true,
            memo: true,
        }
    }
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            threads: 2,
            outer: AppsConfig {
                step_tolerance: 0.02,
                max_evaluations: Some(40),
                deterministic: true,
                ..AppsConfig::default()
            },
            inner: InnerConfig::default(),
            early_abandon: true,
            guide: true,
            frames: None,
            continuation: Some(Continuation::default()),
            lookaheads: DEFAULT_LOOKAHEADS.to_vec(),
            result_smoothness: DEFAULT_RESULT_SMOOTHNESS.to_vec(),
            search_resolution: None,
            search_tolerance: None,
            search_smoothness: None,
            rescue: false,
            untracked_search: false,
            print_search: false,
        }
    }
}
