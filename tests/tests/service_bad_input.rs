//! Bad input over the wire: every malformed request to the coordinator or to a worker gets the
//! right gRPC status with a message naming the offending field, and the services keep serving
//! the requests that are fine. Servers run in-process on `127.0.0.1:0` with a tiny synthetic
//! scene (6×6 particles, 5 frames, 160×120 images) and jobs of two evaluations of two frames,
//! so the whole file runs in about a second.

use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use clothfit_cloth::dynamics::ClothState;
use clothfit_cloth::io::{mask_path, write_mask_png, write_scene};
use clothfit_cloth::model::{Fabric, Pose};
use clothfit_cloth::raster::BitMask;
use clothfit_cloth::scene::InitialPose;
use clothfit_cloth::synth::{lift_corner, LiftCornerParams};
use clothfit_coordinator::fit::InnerConfig;
use clothfit_coordinator::service::{
    decode_scene, is_finished, wire, CoordinatorOptions, CoordinatorService, DispatchConfig,
};
use clothfit_proto::coordinator_client::CoordinatorClient;
use clothfit_proto::worker_client::WorkerClient;
use clothfit_proto::worker_server::{Worker, WorkerServer};
use clothfit_proto::{self as pb, bundle_from_dir, content_id, scene_id};
use clothfit_worker::{WorkerOptions, WorkerService};
use tokio::net::TcpListener;
use tokio::sync::oneshot;
use tokio::task::JoinSet;
use tokio_stream::wrappers::TcpListenerStream;
use tonic::transport::Channel;
use tonic::{Code, Request, Response, Status};

/// Frames of the tiny scene.
const FRAMES: u32 = 5;
/// Image width and height of its cameras.
const SIZE: (u32, u32) = (160, 120);
/// Longest any wait for a job or the pool may take before the test fails (instead of hanging).
const PATIENCE: Duration = Duration::from_secs(120);

// ---------------------------------------------------------------------------------------------
// Fixtures

/// The tiny synthetic scene every case starts from, built once per test binary.
fn scene() -> pb::SceneBundle {
    static SCENE: OnceLock<pb::SceneBundle> = OnceLock::new();
    SCENE
        .get_or_init(|| {
            let synth = lift_corner(&LiftCornerParams {
                resolution: 6,
                frames: FRAMES,
                image_size: SIZE,
                ..LiftCornerParams::default()
            })
            .expect("the synthetic cameras");
            let InitialPose::Known(pose) = synth.scene.initial else {
                unreachable!("the preset always knows its pose")
            };
            let (data, _) = synth.render(&pose).expect("simulating the synthetic scene");
            let dir = tempfile::tempdir().expect("a temporary directory");
            write_scene(dir.path(), &data.scene).expect("writing scene.toml");
            for (camera, masks) in data.scene.cameras.iter().zip(&data.masks) {
                for (frame, mask) in (0..).zip(masks) {
                    let path = mask_path(dir.path(), &camera.name, frame);
                    write_mask_png(&path, mask).expect("writing a mask");
                }
            }
            bundle_from_dir(dir.path()).expect("the scene loads").1
        })
        .clone()
}

/// A PNG of `mask`, as a silhouette's bytes.
fn png_of(mask: &BitMask) -> Vec<u8> {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let path = dir.path().join("mask.png");
    write_mask_png(&path, mask).expect("writing a mask");
    std::fs::read(&path).expect("reading the mask back")
}

/// A job on `scene` that runs two outer evaluations of two frames.
fn job(scene: pb::SceneBundle) -> pb::SubmitJobRequest {
    pb::SubmitJobRequest {
        scene: Some(scene),
        options: Some(pb::JobOptions {
            frames: Some(2),
            max_evaluations: Some(2),
            ..pb::JobOptions::default()
        }),
        name: "bad-input".into(),
    }
}

/// An evaluation of one valid candidate, two frames of the scene `scene_id`.
fn evaluation(scene_id: &str) -> pb::EvaluateRequest {
    pb::EvaluateRequest {
        scene_id: scene_id.into(),
        inner: Some(wire::inner_settings(&InnerConfig::default())),
        candidates: vec![pb::Candidate {
            id: 1,
            fabric: Some(pb::Fabric::from(&Fabric::default())),
            pose: Some(pb::Pose::from(&Pose::default())),
            frames: 2,
            abandon_above: None,
            step: None,
            guide: Vec::new(),
            lookahead: None,
            coarse: None,
            tolerance: None,
            smoothness: None,
            chains: None,
            untracked: false,
            unprinted: false,
        }],
    }
}

/// A valid frame step of the tiny scene: frame 1 from the flat cloth, driven points held
/// where they lie, the start state inline.
fn step_evaluation(scene_id: &str) -> pb::EvaluateRequest {
    let data = decode_scene(&scene()).expect("the tiny scene decodes");
    let pose = Pose::default();
    let start = ClothState::at_rest(data.scene.grid.flat_positions(&pose));
    let targets: Vec<pb::Vec3> = data
        .scene
        .driven
        .iter()
        .map(|d| pb::Vec3::from(&start.positions[d.index]))
        .collect();
    let state = pb::ClothState::from(&start);
    let mut request = evaluation(scene_id);
    request.candidates[0].step = Some(pb::FrameStep {
        frame: 1,
        state_id: content_id(&state),
        state: Some(state),
        targets,
        lookahead: Vec::new(),
        keep_state: true,
        lookahead_bound: None,
    });
    request
}

/// Replaces the first line of `toml` that starts with `key = ` by `line`.
fn replace_line(toml: &str, key: &str, line: &str) -> String {
    let prefix = format!("{key} = ");
    let mut done = false;
    let lines: Vec<&str> = toml
        .lines()
        .map(|l| {
            if !done && l.starts_with(&prefix) {
                done = true;
                line
            } else {
                l
            }
        })
        .collect();
    assert!(done, "scene.toml has no `{key} = ` line:\n{toml}");
    lines.join("\n")
}

/// Fails unless `result` is an error with `code` whose message contains every needle.
#[track_caller]
fn assert_rejected<T>(result: Result<T, Status>, code: Code, needles: &[&str]) {
    let Err(status) = result else {
        panic!("succeeded, expected {code:?} mentioning {needles:?}");
    };
    assert_eq!(status.code(), code, "{needles:?}: {}", status.message());
    for needle in needles {
        assert!(
            status.message().contains(needle),
            "{code:?} message lacks {needle:?}: {}",
            status.message()
        );
    }
}

/// Polls `done` until it holds, failing after [`PATIENCE`].
async fn eventually(what: &str, mut done: impl FnMut() -> bool) {
    tokio::time::timeout(PATIENCE, async {
        while !done() {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await
    .unwrap_or_else(|_| panic!("timed out waiting until {what}"));
}

// ---------------------------------------------------------------------------------------------
// Servers

type Shutdown = Pin<Box<dyn Future<Output = ()> + Send>>;

/// A server on a free port of 127.0.0.1; it shuts down when this is dropped.
struct Served {
    url: String,
    _stop: oneshot::Sender<()>,
}

async fn serve_on_free_port<F, E>(serve: impl FnOnce(TcpListener, Shutdown) -> F) -> Served
where
    F: Future<Output = Result<(), E>> + Send + 'static,
    E: std::fmt::Debug + Send + 'static,
{
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("binding");
    let url = format!("http://{}", listener.local_addr().expect("bound address"));
    let (stop, stopped) = oneshot::channel::<()>();
    let shutdown: Shutdown = Box::pin(async move {
        let _ = stopped.await;
    });
    let server = serve(listener, shutdown);
    tokio::spawn(async move { server.await.expect("serving") });
    Served { url, _stop: stop }
}

/// A real worker with one thread, not registered anywhere.
async fn start_worker() -> Served {
    let service = WorkerService::new(WorkerOptions::default());
    serve_on_free_port(|listener, stop| clothfit_worker::serve(service, listener, None, stop)).await
}

/// A worker that loads scenes properly but answers every evaluation with a candidate id it was
/// never sent.
#[derive(Clone, Default)]
struct LyingWorker {
    evaluations: Arc<AtomicUsize>,
}

#[tonic::async_trait]
impl Worker for LyingWorker {
    async fn load_scene(
        &self,
        request: Request<pb::LoadSceneRequest>,
    ) -> Result<Response<pb::LoadSceneResponse>, Status> {
        let scene = request.into_inner().scene.unwrap_or_default();
        Ok(Response::new(pb::LoadSceneResponse {
            scene_id: scene_id(&scene),
        }))
    }

    async fn evaluate(
        &self,
        request: Request<pb::EvaluateRequest>,
    ) -> Result<Response<pb::EvaluateResponse>, Status> {
        self.evaluations.fetch_add(1, Ordering::SeqCst);
        let results = request
            .into_inner()
            .candidates
            .iter()
            .map(|c| pb::CandidateResult {
                id: c.id + 1000,
                status: pb::CandidateStatus::Complete as i32,
                total_error: 0.0,
                frame_errors: vec![0.0; c.frames as usize],
                ..pb::CandidateResult::default()
            })
            .collect();
        Ok(Response::new(pb::EvaluateResponse { results }))
    }
}

/// An in-memory coordinator and a client of it.
struct Coordinator {
    service: CoordinatorService,
    client: CoordinatorClient<Channel>,
    _served: Served,
}

impl Coordinator {
    async fn start() -> Coordinator {
        Coordinator::with_message_limit(DispatchConfig::default().max_message_bytes).await
    }

    async fn with_message_limit(max_message_bytes: usize) -> Coordinator {
        let options = CoordinatorOptions {
            data: None,
            dispatch: DispatchConfig {
                // Workers registered by the tests send no heartbeats.
                worker_timeout: Duration::from_secs(3600),
                max_message_bytes,
                ..DispatchConfig::default()
            },
            ..CoordinatorOptions::default()
        };
        let service = CoordinatorService::start(&options).expect("starting the coordinator");
        let server = service.clone();
        let served = serve_on_free_port(|listener, stop| server.serve(listener, stop)).await;
        let client = CoordinatorClient::connect(served.url.clone())
            .await
            .expect("connecting to the coordinator");
        Coordinator {
            service,
            client,
            _served: served,
        }
    }

    fn client(&self) -> CoordinatorClient<Channel> {
        self.client.clone()
    }

    async fn submit(&self, request: pb::SubmitJobRequest) -> Result<String, Status> {
        let response = self.client().submit_job(request).await?;
        Ok(response.into_inner().job_id)
    }

    async fn register(&self, url: &str, threads: u32) -> Result<String, Status> {
        let request = pb::RegisterWorkerRequest {
            url: url.into(),
            threads,
            name: "test".into(),
        };
        let response = self.client().register_worker(request).await?;
        Ok(response.into_inner().worker_id)
    }

    async fn job(&self, id: &str) -> Result<pb::Job, Status> {
        let request = pb::GetJobRequest { job_id: id.into() };
        Ok(self.client().get_job(request).await?.into_inner())
    }

    async fn cancel(&self, id: &str) -> Result<pb::Job, Status> {
        let request = pb::CancelJobRequest { job_id: id.into() };
        Ok(self.client().cancel_job(request).await?.into_inner())
    }

    async fn result(&self, id: &str) -> Result<pb::JobResult, Status> {
        let request = pb::GetResultRequest { job_id: id.into() };
        Ok(self.client().get_result(request).await?.into_inner())
    }

    async fn watch(&self, id: &str) -> Result<(), Status> {
        let request = pb::WatchJobRequest { job_id: id.into() };
        self.client().watch_job(request).await.map(drop)
    }

    /// The job once it has finished.
    async fn finished(&self, id: &str) -> pb::Job {
        tokio::time::timeout(PATIENCE, async {
            loop {
                let job = self.job(id).await.expect("GetJob of a submitted job");
                if is_finished(job.state) {
                    return job;
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
        .await
        .expect("the job did not finish in time")
    }

    /// A job of the tiny scene that stays running: nothing evaluates its candidates.
    async fn running_job(&self) -> String {
        assert!(
            self.service.pool().workers().is_empty(),
            "a worker is registered"
        );
        self.submit(job(scene())).await.expect("a valid job")
    }
}

/// Submits the tiny scene's job, edited by `edit`, and checks that it is rejected as an invalid
/// argument whose message contains every needle.
async fn rejects_submission(edit: impl FnOnce(&mut pb::SubmitJobRequest), needles: &[&str]) {
    let coordinator = Coordinator::start().await;
    let mut request = job(scene());
    edit(&mut request);
    assert_rejected(
        coordinator.submit(request).await,
        Code::InvalidArgument,
        needles,
    );
}

/// [`rejects_submission`] of an edit of the scene alone.
async fn rejects_scene(edit: impl FnOnce(&mut pb::SceneBundle), needles: &[&str]) {
    rejects_submission(
        |request| edit(request.scene.as_mut().expect("the job has a scene")),
        needles,
    )
    .await;
}

/// A real worker with the tiny scene loaded, a client of it and the scene's id.
async fn loaded_worker() -> (Served, WorkerClient<Channel>, String) {
    let worker = start_worker().await;
    let mut client = WorkerClient::connect(worker.url.clone())
        .await
        .expect("connecting to the worker");
    let request = pb::LoadSceneRequest {
        scene: Some(scene()),
    };
    let id = client
        .load_scene(request)
        .await
        .expect("LoadScene of the tiny scene")
        .into_inner()
        .scene_id;
    (worker, client, id)
}

/// Sends a worker the valid evaluation edited by `edit` and checks the rejection.
async fn worker_rejects(edit: impl FnOnce(&mut pb::EvaluateRequest), code: Code, needles: &[&str]) {
    let (_worker, mut client, scene_id) = loaded_worker().await;
    let mut request = evaluation(&scene_id);
    edit(&mut request);
    assert_rejected(client.evaluate(request).await, code, needles);
}

// ---------------------------------------------------------------------------------------------
// SubmitJob: the scene

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn submit_without_a_scene_names_scene() {
    rejects_submission(|r| r.scene = None, &["scene: is missing"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scene_toml_that_is_not_toml_names_scene_toml() {
    rejects_scene(
        |s| s.scene_toml = "[scene\nname = ".into(),
        &["scene.toml:1:"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_field_in_scene_toml_names_its_line_and_key() {
    rejects_scene(
        |s| s.scene_toml = format!("colour = \"red\"\n{}", s.scene_toml),
        &["scene.toml:1:", "colour"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn missing_silhouette_names_its_camera_and_frame() {
    let scene = scene();
    let camera = format!("camera {:?}, frame 3", scene.silhouettes[3].camera);
    assert_eq!(
        scene.silhouettes[3].frame, 3,
        "silhouettes go camera by camera"
    );
    rejects_scene(
        |s| drop(s.silhouettes.remove(3)),
        &["missing mask", &camera],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn silhouette_of_the_wrong_size_names_its_field() {
    let small = png_of(&BitMask::from_fn(80, 60, |_, _| true));
    rejects_scene(
        |s| s.silhouettes[3].png = small,
        &["scene.silhouettes[3].png", "80×60", "160×120"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn silhouette_that_is_not_a_png_names_its_field() {
    rejects_scene(
        |s| s.silhouettes[3].png = b"GIF89a, not a PNG".to_vec(),
        &["scene.silhouettes[3].png", "does not decode"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn empty_silhouette_png_names_its_field() {
    rejects_scene(
        |s| s.silhouettes[4].png.clear(),
        &["scene.silhouettes[4].png: is empty"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn silhouette_given_twice_names_the_repeat() {
    let repeat = format!("scene.silhouettes[{}]", scene().silhouettes.len());
    rejects_scene(
        |s| s.silhouettes.push(s.silhouettes[2].clone()),
        &[&repeat, "given twice"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn first_silhouette_without_cloth_names_its_field() {
    let empty = png_of(&BitMask::new(SIZE.0, SIZE.1));
    rejects_scene(
        |s| s.silhouettes[0].png = empty,
        &["scene.silhouettes[0].png", "frame 0 has no cloth pixels"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nan_camera_translation_names_the_field() {
    rejects_scene(
        |s| s.scene_toml = replace_line(&s.scene_toml, "t", "t = [0.0, nan, 3.0]"),
        &["scene.toml", "camera[0].t"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nan_fabric_density_names_the_field() {
    rejects_scene(
        |s| s.scene_toml = replace_line(&s.scene_toml, "density", "density = nan"),
        &["scene.toml", "fabric.density"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn file_path_escaping_the_scene_names_the_file() {
    let escaping = pb::SceneFile {
        path: "../x".into(),
        content: b"frame,x,y,z\n".to_vec(),
    };
    rejects_scene(
        |s| s.files.push(escaping),
        &["scene.files[0].path", "\"../x\""],
    )
    .await;
}

// ---------------------------------------------------------------------------------------------
// SubmitJob: options and name

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn zero_frames_names_options_frames() {
    let options =
        |r: &mut pb::SubmitJobRequest| r.options.as_mut().expect("options").frames = Some(0);
    rejects_submission(options, &["options.frames", "got 0"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn more_frames_than_the_scene_names_options_frames() {
    let options = |r: &mut pb::SubmitJobRequest| {
        r.options.as_mut().expect("options").frames = Some(FRAMES + 1);
    };
    let range = format!("1..={FRAMES}");
    rejects_submission(options, &["options.frames", &range]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn zero_max_evaluations_names_options_max_evaluations() {
    let options = |r: &mut pb::SubmitJobRequest| {
        r.options.as_mut().expect("options").max_evaluations = Some(0);
    };
    rejects_submission(options, &["options.max_evaluations"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn name_over_200_characters_names_name_and_200_is_accepted() {
    rejects_submission(|r| r.name = "é".repeat(201), &["name: longer than 200"]).await;
    let coordinator = Coordinator::start().await;
    let request = pb::SubmitJobRequest {
        name: "é".repeat(200),
        ..job(scene())
    };
    let id = coordinator
        .submit(request)
        .await
        .expect("a 200-character name");
    assert_eq!(
        coordinator
            .job(&id)
            .await
            .expect("GetJob")
            .name
            .chars()
            .count(),
        200
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_message_is_refused_and_the_coordinator_keeps_serving() {
    const LIMIT: usize = 64 << 10;
    let coordinator = Coordinator::with_message_limit(LIMIT).await;
    let mut big = job(scene());
    big.scene
        .as_mut()
        .expect("scene")
        .files
        .push(pb::SceneFile {
            path: "driven/padding.csv".into(),
            content: vec![b'0'; 2 * LIMIT],
        });
    assert!(prost::Message::encoded_len(&big) > LIMIT);
    let Err(status) = coordinator.submit(big).await else {
        panic!("an oversized SubmitJob was accepted");
    };
    assert!(
        matches!(status.code(), Code::OutOfRange | Code::ResourceExhausted),
        "{:?}: {}",
        status.code(),
        status.message()
    );

    let small = job(scene());
    assert!(prost::Message::encoded_len(&small) < LIMIT);
    let id = coordinator
        .submit(small)
        .await
        .expect("a job within the limit");
    assert_eq!(coordinator.job(&id).await.expect("GetJob").id, id);
}

// ---------------------------------------------------------------------------------------------
// Job ids and states

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_job_id_is_not_found_in_every_job_call() {
    let c = Coordinator::start().await;
    let id = "job-0000000000000000";
    let needles = &["job_id", id];
    assert_rejected(c.job(id).await, Code::NotFound, needles);
    assert_rejected(c.result(id).await, Code::NotFound, needles);
    assert_rejected(c.cancel(id).await, Code::NotFound, needles);
    assert_rejected(c.watch(id).await, Code::NotFound, needles);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn empty_job_id_is_invalid_in_every_job_call() {
    let c = Coordinator::start().await;
    let needles = &["job_id: is empty"];
    assert_rejected(c.job("").await, Code::InvalidArgument, needles);
    assert_rejected(c.result("").await, Code::InvalidArgument, needles);
    assert_rejected(c.cancel("").await, Code::InvalidArgument, needles);
    assert_rejected(c.watch("").await, Code::InvalidArgument, needles);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn result_of_a_running_job_is_failed_precondition() {
    let coordinator = Coordinator::start().await;
    let id = coordinator.running_job().await;
    assert_rejected(
        coordinator.result(&id).await,
        Code::FailedPrecondition,
        &["job_id", "has not finished"],
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancelling_a_finished_job_is_failed_precondition() {
    let coordinator = Coordinator::start().await;
    let id = coordinator.running_job().await;
    coordinator
        .cancel(&id)
        .await
        .expect("cancelling a running job");
    let job = coordinator.finished(&id).await;
    assert_eq!(job.state, pb::JobState::Cancelled as i32, "{}", job.message);
    assert_rejected(
        coordinator.cancel(&id).await,
        Code::FailedPrecondition,
        &["job_id", "already finished (cancelled)"],
    );
    assert_rejected(
        coordinator.result(&id).await,
        Code::FailedPrecondition,
        &["job_id", "has no result"],
    );
}

// ---------------------------------------------------------------------------------------------
// RegisterWorker

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn worker_with_zero_threads_names_threads() {
    let coordinator = Coordinator::start().await;
    let result = coordinator.register("http://127.0.0.1:9", 0).await;
    assert_rejected(result, Code::InvalidArgument, &["threads"]);
    assert!(coordinator.service.pool().workers().is_empty());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn worker_url_that_is_not_a_url_names_url() {
    let coordinator = Coordinator::start().await;
    for url in ["not a url", "", "127.0.0.1:50061", "ftp://127.0.0.1:50061"] {
        let result = coordinator.register(url, 1).await;
        assert_rejected(result, Code::InvalidArgument, &["url", &format!("{url:?}")]);
    }
    assert!(coordinator.service.pool().workers().is_empty());
}

// ---------------------------------------------------------------------------------------------
// Worker.Evaluate and LoadScene

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn worker_evaluates_the_unedited_request() {
    let (_worker, mut client, scene_id) = loaded_worker().await;
    let response = client
        .evaluate(evaluation(&scene_id))
        .await
        .expect("Evaluate");
    let results = response.into_inner().results;
    assert_eq!(results.len(), 1);
    assert_eq!(results[0].id, 1);
    assert_eq!(results[0].frame_errors.len(), 2, "{:?}", results[0]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_of_an_unknown_scene_is_failed_precondition() {
    let unknown = |r: &mut pb::EvaluateRequest| r.scene_id = "0".repeat(64);
    worker_rejects(
        unknown,
        Code::FailedPrecondition,
        &["scene_id", "not loaded"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_with_a_nan_fabric_names_the_candidates_field() {
    let nan = |r: &mut pb::EvaluateRequest| {
        r.candidates[0].fabric.as_mut().expect("fabric").stretch = f64::NAN;
    };
    worker_rejects(
        nan,
        Code::InvalidArgument,
        &["candidates[0].fabric.stretch"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn negative_or_nan_look_ahead_or_result_smoothness_weights_name_their_option() {
    type Field = fn(&mut pb::JobOptions) -> &mut Vec<f64>;
    let fields: [(&str, Field); 2] = [
        ("lookaheads", |o| &mut o.lookaheads),
        ("result_smoothness", |o| &mut o.result_smoothness),
    ];
    for (name, field) in fields {
        for (weights, needle) in [
            (vec![0.5, -1.0], format!("options.{name}[1]")),
            (vec![f64::NAN], format!("options.{name}[0]")),
            (vec![1.0; 9], format!("options.{name}: at most 8")),
        ] {
            let options = move |r: &mut pb::SubmitJobRequest| {
                *field(r.options.as_mut().expect("options")) = weights;
            };
            rejects_submission(options, &[needle.as_str()]).await;
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_with_a_negative_look_ahead_or_smoothness_names_the_candidates_field() {
    type Field = fn(&mut pb::Candidate) -> &mut Option<f64>;
    let fields: [(&str, Field); 2] = [
        ("candidates[0].lookahead", |c| &mut c.lookahead),
        ("candidates[0].smoothness", |c| &mut c.smoothness),
    ];
    for (name, field) in fields {
        let negative = move |r: &mut pb::EvaluateRequest| *field(&mut r.candidates[0]) = Some(-0.5);
        worker_rejects(negative, Code::InvalidArgument, &[name]).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_search_resolution_of_one_names_options_search_resolution() {
    let one = |r: &mut pb::SubmitJobRequest| {
        r.options.as_mut().expect("options").search_resolution = Some(1);
    };
    rejects_submission(one, &["options.search_resolution", ">= 2"]).await;
}

/// An optional number of a job's options.
type OptionalField = fn(&mut pb::JobOptions) -> &mut Option<f64>;

/// Each of `bad` in each of `fields` is rejected, the message naming the field and `also`.
async fn rejects_each_value(fields: [(&str, OptionalField); 2], bad: &[f64], also: &[&str]) {
    for (name, field) in fields {
        for &value in bad {
            let set = move |r: &mut pb::SubmitJobRequest| {
                *field(r.options.as_mut().expect("options")) = Some(value);
            };
            rejects_submission(set, &[&[name], also].concat()).await;
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_frame_tolerance_of_zero_or_nan_names_its_option() {
    let fields: [(&str, OptionalField); 2] = [
        ("options.frame_tolerance", |o| &mut o.frame_tolerance),
        ("options.search_frame_tolerance", |o| {
            &mut o.search_frame_tolerance
        }),
    ];
    rejects_each_value(fields, &[0.0, -0.001, f64::NAN, f64::INFINITY], &["> 0"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_negative_or_nan_smoothness_names_its_option() {
    let fields: [(&str, OptionalField); 2] = [
        ("options.smoothness", |o| &mut o.smoothness),
        ("options.search_smoothness", |o| &mut o.search_smoothness),
    ];
    rejects_each_value(fields, &[-0.001, f64::NAN, f64::INFINITY], &[]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_with_a_tolerance_of_zero_names_the_candidates_tolerance() {
    let zero = |r: &mut pb::EvaluateRequest| r.candidates[0].tolerance = Some(0.0);
    worker_rejects(zero, Code::InvalidArgument, &["candidates[0].tolerance"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_with_a_negative_chain_weight_names_the_candidates_chains() {
    let negative = |r: &mut pb::EvaluateRequest| {
        r.candidates[0].chains = Some(pb::Chains {
            lookaheads: vec![0.5, -2.0],
            lost_error: 0.05,
        })
    };
    worker_rejects(
        negative,
        Code::InvalidArgument,
        &["candidates[0].chains.lookaheads[1]", ">= 0"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_with_a_one_particle_grid_names_the_candidates_coarse() {
    let one = |r: &mut pb::EvaluateRequest| r.candidates[0].coarse = Some(1);
    worker_rejects(one, Code::InvalidArgument, &["candidates[0].coarse"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_coarse_step_takes_and_keeps_the_coarse_grids_state() {
    let (_worker, mut client, scene_id) = loaded_worker().await;
    // The scene's 6 × 6 state is not a 4 × 4 grid's.
    let mut fine_state = step_evaluation(&scene_id);
    fine_state.candidates[0].coarse = Some(4);
    assert_rejected(
        client.evaluate(fine_state).await,
        Code::InvalidArgument,
        &["candidates[0].step.state"],
    );
    let data = decode_scene(&scene()).expect("the tiny scene decodes");
    let coarse = data.scene.coarsened(4).expect("a 4 × 4 grid");
    let start = ClothState::at_rest(coarse.grid.flat_positions(&Pose::default()));
    let state = pb::ClothState::from(&start);
    let mut request = step_evaluation(&scene_id);
    request.candidates[0].coarse = Some(4);
    let step = request.candidates[0].step.as_mut().expect("a step");
    step.targets = coarse
        .driven
        .iter()
        .map(|d| pb::Vec3::from(&start.positions[d.index]))
        .collect();
    (step.state_id, step.state) = (content_id(&state), Some(state));
    let result = client
        .evaluate(request)
        .await
        .expect("a coarse step")
        .into_inner()
        .results
        .remove(0);
    let step = result.step.expect("a step's answer");
    let kept = step.state.expect("the kept state");
    assert_eq!(kept.positions.len(), 3 * 16);
    // A step on the scene's grid from the held 4 × 4 state is refused, not simulated.
    let mut fine = step_evaluation(&scene_id);
    let sent = fine.candidates[0].step.as_mut().expect("a step");
    (sent.frame, sent.state_id, sent.state) = (2, step.state_id, None);
    assert_rejected(
        client.evaluate(fine).await,
        Code::InvalidArgument,
        &["candidates[0].step.state_id", "16 particles"],
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_of_zero_frames_names_the_candidates_frames() {
    let zero = |r: &mut pb::EvaluateRequest| r.candidates[0].frames = 0;
    worker_rejects(zero, Code::InvalidArgument, &["candidates[0].frames"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_with_a_bad_guide_names_the_guide() {
    let points = decode_scene(&scene())
        .expect("the tiny scene decodes")
        .scene
        .driven
        .len();
    let nan = |r: &mut pb::EvaluateRequest| {
        let mut guide = vec![pb::Vec3::default(); 2 * points];
        guide[points].y = f64::NAN;
        r.candidates[0].guide = guide;
    };
    let field = format!("candidates[0].guide[{points}]");
    worker_rejects(nan, Code::InvalidArgument, &[&field]).await;
    // Three frames for a two-frame candidate.
    let long = |r: &mut pb::EvaluateRequest| {
        r.candidates[0].guide = vec![pb::Vec3::default(); 3 * points];
    };
    worker_rejects(
        long,
        Code::InvalidArgument,
        &["candidates[0].guide", "at most 2 frames"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn evaluate_without_inner_settings_names_inner() {
    let missing = |r: &mut pb::EvaluateRequest| r.inner = None;
    worker_rejects(missing, Code::InvalidArgument, &["inner: is missing"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wave_of_no_trials_names_inner_wave() {
    let empty = |r: &mut pb::EvaluateRequest| {
        r.inner.as_mut().expect("inner settings").wave = Some(0);
    };
    worker_rejects(empty, Code::InvalidArgument, &["inner.wave", ">= 1"]).await;
}

/// Sends a worker the valid frame step edited by `edit` and checks the rejection.
async fn worker_rejects_step(edit: impl FnOnce(&mut pb::FrameStep), code: Code, needles: &[&str]) {
    let (_worker, mut client, scene_id) = loaded_worker().await;
    let mut request = step_evaluation(&scene_id);
    edit(request.candidates[0].step.as_mut().expect("a step"));
    assert_rejected(client.evaluate(request).await, code, needles);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn worker_steps_from_a_state_it_was_sent_and_then_from_the_one_it_kept() {
    let (_worker, mut client, scene_id) = loaded_worker().await;
    let first = step_evaluation(&scene_id);
    let answer = client
        .evaluate(first.clone())
        .await
        .expect("Evaluate a step");
    let result = answer.into_inner().results.remove(0);
    let step = result.step.expect("a step's answer");
    let kept = step.state.expect("the kept state");
    assert_eq!(step.state_id, content_id(&kept), "kept under its own id");
    assert!(
        step.error.is_finite() && step.error >= 0.0,
        "{}",
        step.error
    );
    // The same step without the state: the worker still holds it.
    let mut again = first.clone();
    let sent = again.candidates[0].step.as_mut().expect("a step");
    sent.state = None;
    sent.keep_state = false;
    let result = client
        .evaluate(again)
        .await
        .expect("held start")
        .into_inner();
    assert_eq!(
        result.results[0].step.as_ref().map(|s| s.error),
        Some(step.error)
    );
    // And on from the state it reached.
    let mut next = first;
    let sent = next.candidates[0].step.as_mut().expect("a step");
    (sent.frame, sent.state_id, sent.state) = (2, step.state_id, None);
    client
        .evaluate(next)
        .await
        .expect("a step from the kept state");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn step_from_a_state_the_worker_does_not_hold_is_failed_precondition() {
    let unknown = |s: &mut pb::FrameStep| {
        s.state = None;
        s.state_id = "f".repeat(64);
    };
    worker_rejects_step(
        unknown,
        Code::FailedPrecondition,
        &["candidates[0].step.state_id"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn step_with_a_state_of_the_wrong_size_names_its_field() {
    let short = |s: &mut pb::FrameStep| {
        if let Some(state) = s.state.as_mut() {
            state.positions.truncate(3);
        }
    };
    worker_rejects_step(
        short,
        Code::InvalidArgument,
        &["candidates[0].step.state.positions"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn step_with_a_state_that_does_not_hash_to_its_id_names_state() {
    let wrong = |s: &mut pb::FrameStep| s.state_id = "0".repeat(64);
    worker_rejects_step(wrong, Code::InvalidArgument, &["step.state", "state_id"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn step_with_a_nan_target_names_the_target() {
    let nan = |s: &mut pb::FrameStep| s.targets[0].y = f64::NAN;
    worker_rejects_step(
        nan,
        Code::InvalidArgument,
        &["candidates[0].step.targets[0].y"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn step_with_a_nan_lookahead_bound_names_the_bound() {
    let nan = |s: &mut pb::FrameStep| s.lookahead_bound = Some(f64::NAN);
    worker_rejects_step(
        nan,
        Code::InvalidArgument,
        &["candidates[0].step.lookahead_bound", "NaN"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn step_with_too_few_targets_names_targets() {
    let none = |s: &mut pb::FrameStep| s.targets.clear();
    worker_rejects_step(
        none,
        Code::InvalidArgument,
        &["step.targets", "driven points"],
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn step_to_frame_zero_or_past_the_scene_names_frame() {
    worker_rejects_step(|s| s.frame = 0, Code::InvalidArgument, &["step.frame"]).await;
    worker_rejects_step(|s| s.frame = FRAMES, Code::InvalidArgument, &["step.frame"]).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn load_scene_of_a_bad_scene_names_the_field() {
    let worker = start_worker().await;
    let mut client = WorkerClient::connect(worker.url.clone())
        .await
        .expect("connecting to the worker");
    let missing = client
        .load_scene(pb::LoadSceneRequest { scene: None })
        .await;
    assert_rejected(missing, Code::InvalidArgument, &["scene: is missing"]);
    let mut bad = scene();
    bad.silhouettes[1].png.clear();
    let empty = client
        .load_scene(pb::LoadSceneRequest { scene: Some(bad) })
        .await;
    assert_rejected(empty, Code::InvalidArgument, &["scene.silhouettes[1].png"]);
}

// ---------------------------------------------------------------------------------------------
// Serving on

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn worker_answering_another_candidate_is_dropped_and_the_job_succeeds() {
    let coordinator = Coordinator::start().await;
    let liar = LyingWorker::default();
    let asked = Arc::clone(&liar.evaluations);
    let lying = serve_on_free_port(|listener, stop| {
        tonic::transport::Server::builder()
            .add_service(WorkerServer::new(liar))
            .serve_with_incoming_shutdown(TcpListenerStream::new(listener), stop)
    })
    .await;
    coordinator
        .register(&lying.url, 4)
        .await
        .expect("registering the lying worker");
    let id = coordinator.submit(job(scene())).await.expect("a valid job");
    let pool = coordinator.service.pool();
    eventually("the lying worker is dropped", || {
        asked.load(Ordering::SeqCst) > 0 && pool.workers().is_empty()
    })
    .await;

    let honest = start_worker().await;
    coordinator
        .register(&honest.url, 1)
        .await
        .expect("registering the real worker");
    let job = coordinator.finished(&id).await;
    assert_eq!(job.state, pb::JobState::Succeeded as i32, "{}", job.message);
    assert_eq!(job.evaluations, 2);
    let urls: Vec<String> = pool.workers().into_iter().map(|w| w.url).collect();
    assert_eq!(urls, [honest.url.as_str()]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_valid_job_completes_while_bad_submissions_are_rejected() {
    let coordinator = Coordinator::start().await;
    let worker = start_worker().await;
    coordinator
        .register(&worker.url, 1)
        .await
        .expect("registering the worker");
    let mut bad = JoinSet::new();
    for k in 0..scene().silhouettes.len() {
        let mut client = coordinator.client();
        let mut request = job(scene());
        request.scene.as_mut().expect("scene").silhouettes[k]
            .png
            .clear();
        bad.spawn(async move { (k, client.submit_job(request).await) });
    }
    let id = coordinator.submit(job(scene())).await.expect("a valid job");
    while let Some(joined) = bad.join_next().await {
        let (k, result) = joined.expect("a bad submission's task");
        let field = format!("scene.silhouettes[{k}].png: is empty");
        assert_rejected(result, Code::InvalidArgument, &[&field]);
    }
    let job = coordinator.finished(&id).await;
    assert_eq!(job.state, pb::JobState::Succeeded as i32, "{}", job.message);
    let result = coordinator
        .result(&id)
        .await
        .expect("the finished job's result");
    assert_eq!(result.fit.expect("fit").frames, 2);
}
