//! The distributed fit under faults, with real coordinator and worker processes: every run
//! must complete with the result the local fit gives, bit for bit (deterministic mode).

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use clothfit_coordinator::fit::fit_local;
use clothfit_coordinator::service::{decode_scene, fit_config, fit_result, is_finished};
use clothfit_proto as pb;
use clothfit_proto::coordinator_client::CoordinatorClient;
use clothfit_tests::cluster::{
    coordinator_args, free_port, runtime, start, worker_args, Process, Signal,
};
use clothfit_tests::synth_bundle;
use tonic::transport::Channel;

const NORMAL_TIMEOUT_MS: u64 = 1500;

/// One cluster at a time: the timeouts assume the processes are not starved of the 2 cores.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}
const NORMAL_DEADLINE_S: f64 = 120.0;

fn options() -> pb::JobOptions {
    pb::JobOptions {
        frames: None,
        max_evaluations: Some(8),
        early_abandon: None,
        warm_start: None,
        deterministic: None,
        frame_steps: None,
        continuation: None,
        adaptive_step: None,
        guide: None,
        lookaheads: Vec::new(),
        search_resolution: None,
        frame_wave: None,
        frame_tolerance: None,
        search_frame_tolerance: None,
        cache: None,
        memo: None,
        rescue: None,
        untracked_search: None,
        print_search: None,
        smoothness: None,
        search_smoothness: None,
        result_smoothness: Vec::new(),
    }
}

/// The test scene (8×8 particles, 10 frames, 160×120), written once per test binary.
fn scene() -> &'static (tempfile::TempDir, pb::SceneBundle) {
    static SCENE: OnceLock<(tempfile::TempDir, pb::SceneBundle)> = OnceLock::new();
    SCENE.get_or_init(|| synth_bundle(8, 10))
}

/// What the same fit gives in this process, without the service.
fn reference() -> &'static pb::FitResult {
    static REFERENCE: OnceLock<pb::FitResult> = OnceLock::new();
    REFERENCE.get_or_init(|| {
        let data = decode_scene(&scene().1).expect("scene decodes");
        let config = fit_config(&options());
        let outcome =
            fit_local(&data, &config, |_| {}, Arc::new(AtomicBool::new(false))).expect("fits");
        fit_result(&outcome)
    })
}

/// Asserts two fits agree in everything but timing.
fn assert_same_fit(found: &pb::FitResult, expected: &pb::FitResult) {
    assert_eq!(found.fabric, expected.fabric, "fabric");
    assert_eq!(found.pose, expected.pose, "pose");
    assert_eq!(found.frame_errors, expected.frame_errors, "frame errors");
    assert_eq!(found.driven, expected.driven, "driven motion");
    assert_eq!(found.positions, expected.positions, "cloth positions");
    assert_eq!(found.outer_evaluations, expected.outer_evaluations);
    assert_eq!(found.abandoned, expected.abandoned);
    let best = |r: &pb::FitResult| -> Vec<(u64, f64)> {
        r.history
            .iter()
            .map(|h| (h.evaluation, h.best_value))
            .collect()
    };
    assert_eq!(best(found), best(expected), "search history");
}

async fn client(port: u16) -> CoordinatorClient<Channel> {
    let url = format!("http://127.0.0.1:{port}");
    let started = Instant::now();
    loop {
        match CoordinatorClient::connect(url.clone()).await {
            Ok(c) => {
                return c
                    .max_decoding_message_size(1 << 30)
                    .max_encoding_message_size(1 << 30)
            }
            Err(e) if started.elapsed() > Duration::from_secs(30) => {
                panic!("cannot reach the coordinator at {url}: {e}")
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
        }
    }
}

async fn submit(port: u16) -> String {
    submit_with(port, options()).await
}

async fn submit_with(port: u16, options: pb::JobOptions) -> String {
    client(port)
        .await
        .submit_job(pb::SubmitJobRequest {
            scene: Some(scene().1.clone()),
            options: Some(options),
            name: "fault test".into(),
        })
        .await
        .expect("job accepted")
        .into_inner()
        .job_id
}

/// Polls the job until `done` holds for it (or a minute passes), reconnecting as needed.
async fn wait_for(port: u16, id: &str, done: impl Fn(&pb::Job) -> bool) -> pb::Job {
    let started = Instant::now();
    loop {
        let job = client(port)
            .await
            .get_job(pb::GetJobRequest {
                job_id: id.to_string(),
            })
            .await
            .map(tonic::Response::into_inner);
        if let Ok(job) = job {
            if done(&job) {
                return job;
            }
            assert!(
                !is_finished(job.state) || done(&job),
                "job ended early: {job:?}"
            );
        }
        assert!(
            started.elapsed() < Duration::from_secs(180),
            "job {id} did not get there in time"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

async fn finished_result(port: u16, id: &str) -> pb::FitResult {
    let job = wait_for(port, id, |j| is_finished(j.state)).await;
    assert_eq!(
        job.state,
        pb::JobState::Succeeded as i32,
        "job failed: {}",
        job.message
    );
    let fit = client(port)
        .await
        .get_result(pb::GetResultRequest {
            job_id: id.to_string(),
        })
        .await
        .expect("result")
        .into_inner()
        .fit
        .expect("fit in result");
    assert_eq!(
        job.best_fabric, fit.fabric,
        "the job reports its best fabric"
    );
    fit
}

/// A coordinator and `workers` workers in `dir`.
fn cluster(
    dir: &Path,
    workers: usize,
    timeout_ms: u64,
    deadline_s: f64,
) -> (u16, Process, Vec<Process>) {
    cluster_with(dir, workers, &[], timeout_ms, deadline_s)
}

/// [`cluster`] with `worker_flags` added to every worker's.
fn cluster_with(
    dir: &Path,
    workers: usize,
    worker_flags: &[&str],
    timeout_ms: u64,
    deadline_s: f64,
) -> (u16, Process, Vec<Process>) {
    let port = free_port();
    let mut worker_command = worker_args(port);
    worker_command.extend(worker_flags.iter().map(|f| f.to_string()));
    let coordinator = start(
        &coordinator_args(port, &dir.join("data"), timeout_ms, deadline_s),
        dir.join("coordinator.log"),
    );
    let workers = (0..workers)
        .map(|k| start(&worker_command, dir.join(format!("worker-{k}.log"))))
        .collect();
    (port, coordinator, workers)
}

#[test]
fn two_workers_give_the_local_result() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let (port, _coordinator, _workers) =
        cluster(dir.path(), 2, NORMAL_TIMEOUT_MS, NORMAL_DEADLINE_S);
    runtime().block_on(async {
        let id = submit(port).await;
        assert_same_fit(&finished_result(port, &id).await, reference());
    });
}

#[test]
fn one_worker_gives_the_same_result_as_two() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let (port, _coordinator, _workers) =
        cluster(dir.path(), 1, NORMAL_TIMEOUT_MS, NORMAL_DEADLINE_S);
    runtime().block_on(async {
        let id = submit(port).await;
        assert_same_fit(&finished_result(port, &id).await, reference());
    });
}

#[test]
fn whole_trials_on_the_workers_give_the_same_result_as_frame_steps() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let (port, _coordinator, _workers) =
        cluster(dir.path(), 2, NORMAL_TIMEOUT_MS, NORMAL_DEADLINE_S);
    runtime().block_on(async {
        let whole = pb::JobOptions {
            frame_steps: Some(false),
            ..options()
        };
        let id = submit_with(port, whole).await;
        assert_same_fit(&finished_result(port, &id).await, reference());
    });
}

#[test]
fn a_coarse_search_on_worker_processes_gives_the_in_process_result() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let (port, _coordinator, _workers) =
        cluster(dir.path(), 2, NORMAL_TIMEOUT_MS, NORMAL_DEADLINE_S);
    let coarse = pb::JobOptions {
        search_resolution: Some(5),
        ..options()
    };
    let data = decode_scene(&scene().1).expect("scene decodes");
    let config = fit_config(&coarse);
    let expected = fit_local(&data, &config, |_| {}, Arc::new(AtomicBool::new(false)))
        .expect("fits in process");
    let expected = fit_result(&expected);
    // The search ran on another cloth than the scene's: the result differs from the
    // scene-grid fit's, and has the scene's particles.
    assert_ne!(expected.frame_errors, reference().frame_errors);
    assert_eq!(expected.positions.len(), reference().positions.len());
    runtime().block_on(async {
        let id = submit_with(port, coarse).await;
        assert_same_fit(&finished_result(port, &id).await, &expected);
    });
}

#[test]
fn workers_that_keep_almost_no_start_states_are_sent_them_again() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    // With no room, a worker keeps only its latest state: most steps find theirs evicted,
    // answer FAILED_PRECONDITION, and must be sent again with the state.
    let (port, _coordinator, _workers) = cluster_with(
        dir.path(),
        2,
        &["--max-cache-mib", "0"],
        NORMAL_TIMEOUT_MS,
        NORMAL_DEADLINE_S,
    );
    runtime().block_on(async {
        let id = submit(port).await;
        assert_same_fit(&finished_result(port, &id).await, reference());
    });
}

#[test]
fn a_killed_worker_loses_no_candidate() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let (port, _coordinator, mut workers) =
        cluster(dir.path(), 2, NORMAL_TIMEOUT_MS, NORMAL_DEADLINE_S);
    runtime().block_on(async {
        let id = submit(port).await;
        wait_for(port, &id, |j| j.evaluations >= 1).await;
        workers.remove(0).kill();
        assert_same_fit(&finished_result(port, &id).await, reference());
    });
    let log = std::fs::read_to_string(dir.path().join("coordinator.log")).unwrap_or_default();
    assert!(
        log.contains("dropping worker"),
        "the dead worker was never dropped:\n{log}"
    );
}

#[test]
fn a_hung_worker_misses_its_deadline_and_its_work_moves() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    // Heartbeats alone would not catch it for a minute: the deadline must.
    let (port, _coordinator, workers) = cluster(dir.path(), 2, 60_000, 8.0);
    runtime().block_on(async {
        let id = submit(port).await;
        wait_for(port, &id, |j| j.evaluations >= 1).await;
        workers[0].signal(Signal::SIGSTOP);
        assert_same_fit(&finished_result(port, &id).await, reference());
    });
    let log = std::fs::read_to_string(dir.path().join("coordinator.log")).unwrap_or_default();
    assert!(
        log.contains("DeadlineExceeded"),
        "no deadline expired:\n{log}"
    );
}

#[test]
fn a_restarted_coordinator_resumes_the_job_from_its_checkpoint() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let (port, coordinator, _workers) =
        cluster(dir.path(), 2, NORMAL_TIMEOUT_MS, NORMAL_DEADLINE_S);
    let rt = runtime();
    let id = rt.block_on(async {
        let id = submit(port).await;
        wait_for(port, &id, |j| j.evaluations >= 2).await;
        id
    });
    coordinator.kill();
    let _restarted = start(
        &coordinator_args(
            port,
            &dir.path().join("data"),
            NORMAL_TIMEOUT_MS,
            NORMAL_DEADLINE_S,
        ),
        dir.path().join("coordinator-restarted.log"),
    );
    rt.block_on(async {
        assert_same_fit(&finished_result(port, &id).await, reference());
    });
    let log =
        std::fs::read_to_string(dir.path().join("coordinator-restarted.log")).unwrap_or_default();
    assert!(
        log.contains("trials answered from the checkpoint"),
        "the restarted coordinator did not use the checkpoint:\n{log}"
    );
}

#[test]
fn workers_started_before_the_coordinator_join_it() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let port = free_port();
    let _workers: Vec<Process> = (0..2)
        .map(|k| {
            start(
                &worker_args(port),
                dir.path().join(format!("worker-{k}.log")),
            )
        })
        .collect();
    std::thread::sleep(Duration::from_millis(500));
    let _coordinator = start(
        &coordinator_args(
            port,
            &dir.path().join("data"),
            NORMAL_TIMEOUT_MS,
            NORMAL_DEADLINE_S,
        ),
        dir.path().join("coordinator.log"),
    );
    runtime().block_on(async {
        let id = submit(port).await;
        assert_same_fit(&finished_result(port, &id).await, reference());
    });
}
