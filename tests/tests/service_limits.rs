//! The coordinator's limits (`--max-scene-mib`, `--max-jobs`, `--max-queued`) and its
//! Prometheus endpoint (`--metrics-listen`), with real coordinator and worker processes.

use std::io::{Read, Write};
use std::path::Path;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use clothfit_coordinator::service::{is_finished, scene_bytes};
use clothfit_proto as pb;
use clothfit_proto::coordinator_client::CoordinatorClient;
use clothfit_tests::cluster::{coordinator_args, free_port, start, worker_args, Process};
use clothfit_tests::synth_bundle;
use tokio::sync::Mutex;
use tonic::transport::Channel;
use tonic::Code;

/// One cluster at a time: the timings assume the processes are not starved of the 2 cores.
/// An async lock, as it is held across the tests' awaits.
static SERIAL: Mutex<()> = Mutex::const_new(());

/// The test scene (8×8 particles, 10 frames, 160×120), written once per test binary.
fn scene() -> &'static (tempfile::TempDir, pb::SceneBundle) {
    static SCENE: OnceLock<(tempfile::TempDir, pb::SceneBundle)> = OnceLock::new();
    SCENE.get_or_init(|| synth_bundle(8, 10))
}

fn request(bundle: pb::SceneBundle) -> pb::SubmitJobRequest {
    pb::SubmitJobRequest {
        scene: Some(bundle),
        options: Some(pb::JobOptions {
            max_evaluations: Some(8),
            ..Default::default()
        }),
        name: "limits".into(),
    }
}

/// A coordinator on a free port with `extra` flags, storing in `dir`.
fn coordinator(dir: &Path, extra: &[&str]) -> (Process, u16) {
    let port = free_port();
    let mut args = coordinator_args(port, &dir.join("store"), 5000, 120.0);
    args.extend(extra.iter().map(|s| s.to_string()));
    (start(&args, dir.join("coordinator.log")), port)
}

async fn client(port: u16) -> CoordinatorClient<Channel> {
    CoordinatorClient::connect(format!("http://127.0.0.1:{port}"))
        .await
        .expect("connects")
        .max_encoding_message_size(64 << 20)
}

async fn wait_finished(client: &mut CoordinatorClient<Channel>, id: &str) -> pb::Job {
    let started = Instant::now();
    loop {
        let job = client
            .get_job(pb::GetJobRequest { job_id: id.into() })
            .await
            .expect("job")
            .into_inner();
        if is_finished(job.state) {
            return job;
        }
        assert!(
            started.elapsed() < Duration::from_secs(240),
            "job {id} did not finish: {job:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// `GET /metrics` on `addr`, as plain HTTP/1.1.
fn scrape(addr: &str) -> String {
    let mut stream = std::net::TcpStream::connect(addr).expect("metrics endpoint reachable");
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .expect("timeout set");
    write!(
        stream,
        "GET /metrics HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .expect("request sent");
    let mut response = String::new();
    stream.read_to_string(&mut response).expect("response read");
    let (head, body) = response.split_once("\r\n\r\n").expect("an HTTP response");
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    assert!(head.contains("openmetrics-text"), "{head}");
    body.to_string()
}

/// The value of the sample `name` (with its labels, as written), if present.
fn sample(text: &str, name: &str) -> Option<f64> {
    text.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.trim().parse().ok())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scene_over_max_scene_mib_is_refused_before_it_is_decoded() {
    let _serial = SERIAL.lock().await;
    let dir = tempfile::tempdir().expect("temp dir");
    let (_coordinator, port) = coordinator(dir.path(), &["--max-scene-mib", "1"]);
    let mut client = client(port).await;

    let mut big = scene().1.clone();
    // Content no scene check would accept: the size must be refused first.
    big.files.push(pb::SceneFile {
        path: "padding.bin".into(),
        content: vec![0xff; 3 << 19],
    });
    let size = scene_bytes(&big) as f64 / f64::from(1 << 20);
    let e = client
        .submit_job(request(big))
        .await
        .expect_err("over the limit");
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    assert_eq!(
        e.message(),
        format!("scene is {size:.1} MiB, over --max-scene-mib 1")
    );

    // The scene itself is under the limit.
    client
        .submit_job(request(scene().1.clone()))
        .await
        .expect("a small scene is accepted");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jobs_over_max_jobs_are_refused_until_one_finishes() {
    let _serial = SERIAL.lock().await;
    let dir = tempfile::tempdir().expect("temp dir");
    // No workers: the first job stays unfinished until cancelled.
    let (_coordinator, port) = coordinator(dir.path(), &["--max-jobs", "1"]);
    let mut client = client(port).await;

    let first = client
        .submit_job(request(scene().1.clone()))
        .await
        .expect("the first job is accepted")
        .into_inner()
        .job_id;
    let e = client
        .submit_job(request(scene().1.clone()))
        .await
        .expect_err("a second unfinished job is over the limit");
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    assert!(e.message().contains("--max-jobs 1"), "{}", e.message());
    let listed = client
        .list_jobs(pb::ListJobsRequest {})
        .await
        .expect("jobs")
        .into_inner()
        .jobs;
    assert_eq!(listed.len(), 1, "a refused job is not stored");

    client
        .cancel_job(pb::CancelJobRequest {
            job_id: first.clone(),
        })
        .await
        .expect("cancels");
    let job = wait_finished(&mut client, &first).await;
    assert_eq!(job.state, pb::JobState::Cancelled as i32);
    client
        .submit_job(request(scene().1.clone()))
        .await
        .expect("a slot is free once the first job finished");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_queues_at_most_max_queued_candidates_and_metrics_count_its_work() {
    let _serial = SERIAL.lock().await;
    let dir = tempfile::tempdir().expect("temp dir");
    let (coordinator, port) = coordinator(
        dir.path(),
        &[
            "--max-queued",
            "1",
            "--metrics-listen",
            "127.0.0.1:0",
            "--log-format",
            "json",
        ],
    );
    let metrics = coordinator.metrics.clone().expect("a `metrics on` line");
    let mut args = worker_args(port);
    args.extend(["--log-format".to_string(), "json".to_string()]);
    let _worker = start(&args, dir.path().join("worker.log"));
    let mut client = client(port).await;

    let id = client
        .submit_job(request(scene().1.clone()))
        .await
        .expect("accepted")
        .into_inner()
        .job_id;
    // The search polls 4 points at once and the one worker runs one: without the limit, 3
    // would wait in the queue.
    let mut deepest = 0.0f64;
    let started = Instant::now();
    loop {
        let text = tokio::task::spawn_blocking({
            let metrics = metrics.clone();
            move || scrape(&metrics)
        })
        .await
        .expect("joins");
        let depth = sample(&text, "clothfit_queued_candidates").expect("queue depth");
        deepest = deepest.max(depth);
        let job = client
            .get_job(pb::GetJobRequest { job_id: id.clone() })
            .await
            .expect("job")
            .into_inner();
        if is_finished(job.state) {
            assert_eq!(job.state, pb::JobState::Succeeded as i32, "{}", job.message);
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(240), "{job:?}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(deepest, 1.0, "the queue never held more than --max-queued");

    let text = tokio::task::spawn_blocking(move || scrape(&metrics))
        .await
        .expect("joins");
    let completed = sample(&text, "clothfit_evaluations_total{outcome=\"completed\"}")
        .expect("completed evaluations");
    let abandoned = sample(&text, "clothfit_evaluations_total{outcome=\"abandoned\"}")
        .expect("abandoned evaluations");
    assert!(completed + abandoned >= 8.0, "{text}");
    for outcome in ["failed", "resent", "withdrawn"] {
        let name = format!("clothfit_evaluations_total{{outcome=\"{outcome}\"}}");
        assert!(sample(&text, &name).is_some(), "no {name} in\n{text}");
    }
    let timed = sample(&text, "clothfit_evaluation_seconds_count").expect("latency count");
    assert_eq!(
        timed,
        completed
            + abandoned
            + sample(&text, "clothfit_evaluations_total{outcome=\"failed\"}").unwrap_or(0.0)
    );
    assert!(sample(&text, "clothfit_evaluation_seconds_sum").is_some_and(|s| s > 0.0));
    assert!(sample(&text, "clothfit_evaluation_seconds_bucket{le=\"+Inf\"}") == Some(timed));
    assert_eq!(sample(&text, "clothfit_queued_candidates"), Some(0.0));
    assert_eq!(sample(&text, "clothfit_workers_alive"), Some(1.0));
    assert_eq!(
        sample(&text, "clothfit_jobs{state=\"succeeded\"}"),
        Some(1.0)
    );
    assert_eq!(sample(&text, "clothfit_jobs{state=\"running\"}"), Some(0.0));

    // The logs are JSON lines whose spans name the job (and, on the worker, the worker).
    let span_of = |log: &str, message: &str| {
        let text = std::fs::read_to_string(dir.path().join(log)).expect("log written");
        text.lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .find(|l| l["fields"]["message"] == message)
            .map(|l| l["span"].clone())
            .unwrap_or_else(|| panic!("no JSON `{message}` line in {log}:\n{text}"))
    };
    let finished = span_of("coordinator.log", "job finished");
    assert_eq!(finished["job"], id.as_str(), "{finished}");
    let loaded = span_of("worker.log", "scene loaded");
    assert_eq!(loaded["job"], id.as_str(), "{loaded}");
    assert!(
        loaded["worker"]
            .as_str()
            .is_some_and(|w| w.starts_with("w-")),
        "{loaded}"
    );
}
