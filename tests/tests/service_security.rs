//! TLS and the cluster token, with real coordinator and worker processes on loopback (and an
//! in-process coordinator where the test must see its worker pool). Certificates are made at
//! test time by a throwaway CA; nothing secret is committed.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

use clothfit_coordinator::service::{is_finished, CoordinatorOptions, CoordinatorService};
use clothfit_proto as pb;
use clothfit_proto::coordinator_client::CoordinatorClient;
use clothfit_proto::security::{AuthChannel, ClientSecurity, ServerSecurity, Token};
use clothfit_proto::worker_client::WorkerClient;
use clothfit_tests::cluster::{coordinator_args, free_port, runtime, start, wait_for_log, Process};
use clothfit_tests::{clothfit_bin, synth_bundle};
use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, Issuer, KeyPair};
use tonic::Code;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::HealthCheckRequest;

const TOKEN: &str = "cluster-token-5f1c9e";
const WRONG_TOKEN: &str = "wrong-token-a83b2d";
/// Longest any wait may take before the test fails instead of hanging.
const PATIENCE: Duration = Duration::from_secs(120);

/// One cluster at a time: the timeouts assume the processes are not starved of the 2 cores.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

// ---------------------------------------------------------------------------------------------
// Fixtures

/// A CA, a server certificate for 127.0.0.1 and localhost, a client certificate, both signed
/// by the CA, a second CA that signed neither, and the token files.
struct Pki {
    dir: tempfile::TempDir,
}

impl Pki {
    fn path(&self, name: &str) -> String {
        self.dir
            .path()
            .join(name)
            .to_str()
            .expect("utf-8")
            .to_string()
    }

    fn ca(&self) -> PathBuf {
        self.dir.path().join("ca.pem")
    }

    /// The client settings of a caller trusting `ca`, optionally presenting the client
    /// certificate, with `token`.
    fn client(&self, ca: &str, client_cert: bool, token: Option<&str>) -> ClientSecurity {
        let identity = (
            self.dir.path().join("client.pem"),
            self.dir.path().join("client.key"),
        );
        ClientSecurity::default()
            .with_token(token.map(|t| Token::new(t, "test").expect("a valid token")))
            .with_tls(
                &self.dir.path().join(ca),
                client_cert.then_some((identity.0.as_path(), identity.1.as_path())),
            )
            .expect("the test certificates load")
    }
}

fn pki() -> &'static Pki {
    static PKI: OnceLock<Pki> = OnceLock::new();
    PKI.get_or_init(|| {
        let dir = tempfile::tempdir().expect("temp dir");
        let write = |name: &str, text: &str| {
            std::fs::write(dir.path().join(name), text).expect("writing a test file")
        };
        let ca = |name: &str| {
            let mut params = CertificateParams::new(Vec::<String>::new()).expect("CA params");
            params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
            params.distinguished_name.push(DnType::CommonName, name);
            let key = KeyPair::generate().expect("CA key");
            let cert = params.self_signed(&key).expect("CA certificate");
            (cert.pem(), Issuer::new(params, key))
        };
        let (ca_pem, issuer) = ca("clothfit test CA");
        write("ca.pem", &ca_pem);
        write("other-ca.pem", &ca("another CA").0);
        for (name, sans) in [
            (
                "server",
                vec!["127.0.0.1".to_string(), "localhost".to_string()],
            ),
            ("client", vec!["coordinator".to_string()]),
        ] {
            let mut params = CertificateParams::new(sans).expect("leaf params");
            params.distinguished_name.push(DnType::CommonName, name);
            let key = KeyPair::generate().expect("leaf key");
            let cert = params.signed_by(&key, &issuer).expect("leaf certificate");
            write(&format!("{name}.pem"), &cert.pem());
            write(&format!("{name}.key"), &key.serialize_pem());
        }
        write("token", &format!("{TOKEN}\n"));
        write("wrong-token", &format!("{WRONG_TOKEN}\n"));
        Pki { dir }
    })
}

/// A tiny scene (6×6 particles, 3 frames, 160×120), written once per test binary.
fn scene() -> &'static pb::SceneBundle {
    static SCENE: OnceLock<(tempfile::TempDir, pb::SceneBundle)> = OnceLock::new();
    &SCENE.get_or_init(|| synth_bundle(6, 3)).1
}

fn job() -> pb::SubmitJobRequest {
    pb::SubmitJobRequest {
        scene: Some(scene().clone()),
        options: Some(pb::JobOptions {
            frames: Some(2),
            max_evaluations: Some(2),
            ..Default::default()
        }),
        name: "security test".into(),
    }
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

/// A coordinator process on a free port with `extra` flags; returns it and its port.
fn coordinator(dir: &Path, extra: &[String]) -> (Process, u16) {
    let port = free_port();
    let mut args = coordinator_args(port, &dir.join("data"), 1500, 60.0);
    args.extend_from_slice(extra);
    (start(&args, dir.join("coordinator.log")), port)
}

/// A one-thread worker process registering at `coordinator`, with `extra` flags.
fn worker(dir: &Path, name: &str, coordinator: &str, extra: &[String]) -> Process {
    let mut args = strings(&[
        "worker",
        "--listen",
        "127.0.0.1:0",
        "--coordinator",
        coordinator,
        "--threads",
        "1",
    ]);
    args.extend_from_slice(extra);
    start(&args, dir.join(format!("{name}.log")))
}

/// Connects and returns a client, or the connection's error.
async fn coordinator_client(
    url: &str,
    security: &ClientSecurity,
) -> Result<CoordinatorClient<AuthChannel>, String> {
    let endpoint = security.endpoint(url).map_err(|e| e.to_string())?;
    let channel = tokio::time::timeout(Duration::from_secs(20), endpoint.connect())
        .await
        .map_err(|_| "connecting timed out".to_string())?
        .map_err(|e| clothfit_proto::security::error_chain(&e))?;
    Ok(CoordinatorClient::new(security.intercept(channel))
        .max_decoding_message_size(1 << 30)
        .max_encoding_message_size(1 << 30))
}

/// `ListJobs` through a fresh connection: the jobs, or why not (connection or call).
async fn list_jobs(url: &str, security: &ClientSecurity) -> Result<Vec<pb::Job>, tonic::Status> {
    let mut client = coordinator_client(url, security)
        .await
        .map_err(tonic::Status::unavailable)?;
    tokio::time::timeout(
        Duration::from_secs(20),
        client.list_jobs(pb::ListJobsRequest {}),
    )
    .await
    .map_err(|_| tonic::Status::deadline_exceeded("the call timed out"))?
    .map(|r| r.into_inner().jobs)
}

/// Whether the health service at `url` says SERVING, through `security`'s transport.
async fn health(url: &str, security: &ClientSecurity) -> Result<bool, String> {
    let endpoint = security.endpoint(url).map_err(|e| e.to_string())?;
    let channel = endpoint
        .connect()
        .await
        .map_err(|e| clothfit_proto::security::error_chain(&e))?;
    // No token on purpose: health must answer without one.
    let response = HealthClient::new(channel)
        .check(HealthCheckRequest {
            service: String::new(),
        })
        .await
        .map_err(|s| format!("{:?}: {}", s.code(), s.message()))?;
    Ok(response.into_inner().status == ServingStatus::Serving as i32)
}

/// Asserts `result` failed as unauthenticated, quoting neither token.
fn assert_unauthenticated<T: std::fmt::Debug>(result: Result<T, tonic::Status>, what: &str) {
    let status = result.expect_err(what);
    assert_eq!(status.code(), Code::Unauthenticated, "{what}: {status:?}");
    for token in [TOKEN, WRONG_TOKEN] {
        assert!(
            !status.message().contains(token),
            "{what}: the message quotes a token: {}",
            status.message()
        );
    }
}

/// Polls until `done` holds for the job, through `security`.
async fn wait_for_job(
    url: &str,
    security: &ClientSecurity,
    id: &str,
    done: impl Fn(&pb::Job) -> bool,
) -> pb::Job {
    let started = Instant::now();
    loop {
        let mut client = coordinator_client(url, security).await.expect("reconnects");
        let job = client
            .get_job(pb::GetJobRequest {
                job_id: id.to_string(),
            })
            .await
            .expect("the job exists")
            .into_inner();
        if done(&job) {
            return job;
        }
        assert!(started.elapsed() < PATIENCE, "job {id} stuck: {job:?}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Runs `clothfit ARGS…` with `CLOTHFIT_TOKEN` set as given (or unset).
fn clothfit_with_token(args: &[&str], token: Option<&str>) -> std::process::Output {
    let mut command = std::process::Command::new(clothfit_bin());
    command
        .args(args)
        .env("RUST_LOG", "warn")
        .env_remove("CLOTHFIT_TOKEN");
    if let Some(token) = token {
        command.env("CLOTHFIT_TOKEN", token);
    }
    command.output().expect("clothfit runs")
}

fn assert_no_token_in(log_path: &Path) {
    let log = std::fs::read_to_string(log_path).unwrap_or_default();
    for token in [TOKEN, WRONG_TOKEN] {
        assert!(
            !log.contains(token),
            "{} quotes a token:\n{log}",
            log_path.display()
        );
    }
}

/// Flags that serve TLS with the test server certificate.
fn server_tls(pki: &Pki) -> Vec<String> {
    strings(&[
        "--tls-cert",
        &pki.path("server.pem"),
        "--tls-key",
        &pki.path("server.key"),
    ])
}

fn token_file(pki: &Pki, name: &str) -> Vec<String> {
    strings(&["--token-file", &pki.path(name)])
}

// ---------------------------------------------------------------------------------------------
// The token

#[test]
fn a_token_guards_every_call_but_health() {
    let _serial = serial();
    let pki = pki();
    let dir = tempfile::tempdir().expect("temp dir");
    let (_coordinator, port) = coordinator(dir.path(), &token_file(pki, "token"));
    let url = format!("http://127.0.0.1:{port}");
    let token =
        |t: &str| ClientSecurity::default().with_token(Some(Token::new(t, "test").expect("valid")));
    runtime().block_on(async {
        assert_unauthenticated(
            list_jobs(&url, &ClientSecurity::default()).await,
            "no token",
        );
        assert_unauthenticated(
            list_jobs(&url, &token(WRONG_TOKEN)).await,
            "the wrong token",
        );
        assert!(list_jobs(&url, &token(TOKEN))
            .await
            .expect("the right token works")
            .is_empty());
        assert_eq!(health(&url, &ClientSecurity::default()).await, Ok(true));

        // Reflection is guarded too: it is part of the API, not a probe.
        let reflect = |security: ClientSecurity| {
            let url = url.clone();
            async move {
                use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
                use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
                use tonic_reflection::pb::v1::ServerReflectionRequest;
                let channel = security
                    .endpoint(&url)
                    .expect("url")
                    .connect()
                    .await
                    .expect("connects");
                let request = ServerReflectionRequest {
                    host: String::new(),
                    message_request: Some(MessageRequest::ListServices(String::new())),
                };
                ServerReflectionClient::new(security.intercept(channel))
                    .server_reflection_info(tokio_stream::once(request))
                    .await
                    .map(|_| ())
            }
        };
        assert_unauthenticated(
            reflect(ClientSecurity::default()).await,
            "reflection, no token",
        );
        reflect(token(TOKEN))
            .await
            .expect("reflection with the token");
    });

    // The command-line client: the token from the environment.
    let url_arg = url.as_str();
    let refused = clothfit_with_token(&["jobs", "--coordinator", url_arg], None);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success() && stderr.contains("Unauthenticated"),
        "{stderr}"
    );
    let wrong = clothfit_with_token(&["jobs", "--coordinator", url_arg], Some(WRONG_TOKEN));
    let stderr = String::from_utf8_lossy(&wrong.stderr);
    assert!(
        !wrong.status.success() && !stderr.contains(WRONG_TOKEN),
        "{stderr}"
    );
    let listed = clothfit_with_token(&["jobs", "--coordinator", url_arg], Some(TOKEN));
    assert!(
        listed.status.success() && String::from_utf8_lossy(&listed.stdout).contains("no jobs"),
        "{}",
        String::from_utf8_lossy(&listed.stderr)
    );
    assert_no_token_in(&dir.path().join("coordinator.log"));
}

#[test]
fn a_worker_with_the_wrong_token_cannot_register() {
    let _serial = serial();
    let pki = pki();
    let dir = tempfile::tempdir().expect("temp dir");
    runtime().block_on(async {
        let service = CoordinatorService::start(&CoordinatorOptions {
            security: ServerSecurity::default()
                .with_token(Some(Token::new(TOKEN, "test").expect("valid"))),
            ..CoordinatorOptions::default()
        })
        .expect("starting the coordinator");
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("binds");
        let url = format!("http://{}", listener.local_addr().expect("bound"));
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let served = tokio::spawn(service.clone().serve(listener, async move {
            let _ = stopped.await;
        }));

        // Straight over the wire: refused, and nothing joins the pool.
        let wrong = ClientSecurity::default()
            .with_token(Some(Token::new(WRONG_TOKEN, "t").expect("valid")));
        let mut client = coordinator_client(&url, &wrong).await.expect("connects");
        let registered = client
            .register_worker(pb::RegisterWorkerRequest {
                url: "http://127.0.0.1:9".into(),
                threads: 1,
                name: "intruder".into(),
            })
            .await;
        assert_unauthenticated(registered, "registering with the wrong token");

        // A real worker with the wrong token says why it cannot join, and never does.
        let intruder = worker(
            dir.path(),
            "intruder",
            &url,
            &token_file(pki, "wrong-token"),
        );
        let log = dir.path().join("intruder.log");
        wait_for_log(
            &log,
            "the coordinator refused this worker",
            PATIENCE,
            "the worker never reported the refusal",
        )
        .await;
        tokio::time::sleep(Duration::from_secs(1)).await;
        assert!(
            service.pool().workers().is_empty(),
            "{:?}",
            service.pool().workers()
        );
        assert_no_token_in(&log);
        drop(intruder);

        // The same worker with the right token joins: the refusal was the token's doing.
        let _member = worker(dir.path(), "member", &url, &token_file(pki, "token"));
        let started = Instant::now();
        while service.pool().workers().is_empty() {
            assert!(
                started.elapsed() < PATIENCE,
                "the worker with the right token never joined"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let _ = stop.send(());
        let _ = served.await;
    });
}

// ---------------------------------------------------------------------------------------------
// TLS

#[test]
fn a_tls_coordinator_refuses_plain_text_and_unknown_cas() {
    let _serial = serial();
    let pki = pki();
    let dir = tempfile::tempdir().expect("temp dir");
    let mut flags = server_tls(pki);
    flags.extend(token_file(pki, "token"));
    let (_coordinator, port) = coordinator(dir.path(), &flags);
    let https = format!("https://127.0.0.1:{port}");
    let http = format!("http://127.0.0.1:{port}");
    runtime().block_on(async {
        let plain =
            ClientSecurity::default().with_token(Some(Token::new(TOKEN, "t").expect("valid")));
        let e = list_jobs(&http, &plain)
            .await
            .expect_err("plain text to a TLS port");
        assert_ne!(e.code(), Code::Ok);

        let stranger = pki.client("other-ca.pem", false, Some(TOKEN));
        let e = list_jobs(&https, &stranger)
            .await
            .expect_err("a CA that did not sign it");
        assert!(e.message().contains("certificate"), "{e:?}");

        assert_unauthenticated(
            list_jobs(&https, &pki.client("ca.pem", false, None)).await,
            "TLS, no token",
        );
        let trusted = pki.client("ca.pem", false, Some(TOKEN));
        assert!(list_jobs(&https, &trusted)
            .await
            .expect("TLS and the token")
            .is_empty());
        assert_eq!(
            health(&https, &pki.client("ca.pem", false, None)).await,
            Ok(true)
        );
    });

    // The command line: https:// needs --tls-ca, and works with it.
    let ca = pki.ca();
    let ca = ca.to_str().expect("utf-8");
    let no_ca = clothfit_with_token(&["jobs", "--coordinator", &https], Some(TOKEN));
    let stderr = String::from_utf8_lossy(&no_ca.stderr);
    assert!(
        !no_ca.status.success() && stderr.contains("--tls-ca"),
        "{stderr}"
    );
    let listed = clothfit_with_token(
        &["jobs", "--coordinator", &https, "--tls-ca", ca],
        Some(TOKEN),
    );
    assert!(
        listed.status.success() && String::from_utf8_lossy(&listed.stdout).contains("no jobs"),
        "{}",
        String::from_utf8_lossy(&listed.stderr)
    );
    // So does the health probe of the images, with no token.
    let probe = clothfit_with_token(&["health", &https, "--tls-ca", ca], None);
    assert!(
        probe.status.success(),
        "{}",
        String::from_utf8_lossy(&probe.stderr)
    );
    let plain_probe = clothfit_with_token(&["health", &http], None);
    assert!(!plain_probe.status.success(), "a plain probe of a TLS port");
}

/// A coordinator and one worker, both serving TLS with the token; the worker demands client
/// certificates, and the coordinator presents one only when `client_cert`.
fn tls_cluster(dir: &Path, client_cert: bool) -> (u16, Process, Process) {
    let pki = pki();
    let mut flags = server_tls(pki);
    flags.extend(token_file(pki, "token"));
    flags.extend(strings(&["--tls-ca", &pki.path("ca.pem")]));
    let mut coordinator_flags = flags.clone();
    if client_cert {
        coordinator_flags.extend(strings(&[
            "--tls-client-cert",
            &pki.path("client.pem"),
            "--tls-client-key",
            &pki.path("client.key"),
        ]));
    }
    let (coordinator, port) = coordinator(dir, &coordinator_flags);
    let mut worker_flags = flags;
    worker_flags.extend(strings(&["--tls-client-ca", &pki.path("ca.pem")]));
    let worker = worker(
        dir,
        "worker",
        &format!("https://127.0.0.1:{port}"),
        &worker_flags,
    );
    (port, coordinator, worker)
}

#[test]
fn a_tls_cluster_with_a_token_and_client_certificates_completes_a_job() {
    let _serial = serial();
    let pki = pki();
    let dir = tempfile::tempdir().expect("temp dir");
    let (port, _coordinator, _worker) = tls_cluster(dir.path(), true);
    let url = format!("https://127.0.0.1:{port}");
    let client = pki.client("ca.pem", false, Some(TOKEN));
    let id = runtime().block_on(async {
        let mut c = coordinator_client(&url, &client).await.expect("connects");
        let id = c
            .submit_job(job())
            .await
            .expect("job accepted")
            .into_inner()
            .job_id;
        let job = wait_for_job(&url, &client, &id, |j| is_finished(j.state)).await;
        assert_eq!(job.state, pb::JobState::Succeeded as i32, "{}", job.message);
        assert_eq!(job.evaluations, 2, "{job:?}");
        id
    });
    let ca = pki.ca();
    let listed = clothfit_with_token(
        &[
            "jobs",
            "--coordinator",
            &url,
            "--tls-ca",
            ca.to_str().expect("utf-8"),
        ],
        Some(TOKEN),
    );
    let stdout = String::from_utf8_lossy(&listed.stdout);
    assert!(listed.status.success() && stdout.contains(&id), "{stdout}");
    assert_no_token_in(&dir.path().join("coordinator.log"));
    assert_no_token_in(&dir.path().join("worker.log"));
}

#[test]
fn a_worker_demanding_client_certificates_turns_away_a_coordinator_without_one() {
    let _serial = serial();
    let pki = pki();
    let dir = tempfile::tempdir().expect("temp dir");
    let (port, _coordinator, worker) = tls_cluster(dir.path(), false);
    let url = format!("https://127.0.0.1:{port}");
    let client = pki.client("ca.pem", false, Some(TOKEN));
    let worker_url = format!("https://{}", worker.addr);
    runtime().block_on(async {
        // Straight to the worker: no client certificate, no service; with one, it answers.
        let load = |security: ClientSecurity| {
            let url = worker_url.clone();
            async move {
                let endpoint = security.endpoint(&url).map_err(|e| e.to_string())?;
                let channel = endpoint
                    .connect()
                    .await
                    .map_err(|e| clothfit_proto::security::error_chain(&e))?;
                WorkerClient::new(security.intercept(channel))
                    .max_encoding_message_size(1 << 30)
                    .load_scene(pb::LoadSceneRequest {
                        scene: Some(scene().clone()),
                    })
                    .await
                    .map(|r| r.into_inner().scene_id)
                    .map_err(|s| format!("{:?}: {}", s.code(), s.message()))
            }
        };
        load(pki.client("ca.pem", false, Some(TOKEN)))
            .await
            .expect_err("a worker demanding client certificates served a caller without one");
        load(pki.client("ca.pem", true, Some(TOKEN)))
            .await
            .expect("a caller with a client certificate is served");

        // Through the coordinator: the job makes no progress, and the coordinator says why.
        let mut c = coordinator_client(&url, &client).await.expect("connects");
        let id = c
            .submit_job(job())
            .await
            .expect("job accepted")
            .into_inner()
            .job_id;
        wait_for_log(
            &dir.path().join("coordinator.log"),
            "dropping worker",
            PATIENCE,
            "the coordinator never gave up on the worker",
        )
        .await;
        let job = wait_for_job(&url, &client, &id, |_| true).await;
        assert_eq!(job.evaluations, 0, "{job:?}");
        assert!(!is_finished(job.state), "{job:?}");
    });
}
