//! Real coordinator and worker processes for the service tests: started from the `clothfit`
//! binary on loopback, stopped (killed) when dropped, with their logs kept in a directory.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

pub use nix::sys::signal::Signal;
use nix::unistd::Pid;

use crate::clothfit_bin;

/// One running process.
pub struct Process {
    child: Child,
    /// Where it listens (`host:port`).
    pub addr: String,
    /// Where it serves metrics (`host:port`), when started with `--metrics-listen`.
    pub metrics: Option<String>,
}

impl Process {
    /// Starts `clothfit ARGS…` and waits for its `listening on` line (taking a `metrics on`
    /// line printed before it); stderr goes to `log`.
    pub fn start(args: &[&str], log: &Path) -> Process {
        let stderr = File::create(log).expect("log file");
        let mut child = Command::new(clothfit_bin())
            .args(args)
            .env("RUST_LOG", "info")
            // Tests give tokens by file, so a token in the shell changes nothing.
            .env_remove("CLOTHFIT_TOKEN")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .expect("clothfit starts");
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Some(addr) = line.strip_prefix("metrics on ") {
                    let _ = tx.send((false, addr.trim().to_string()));
                }
                if let Some(addr) = line.strip_prefix("listening on ") {
                    let _ = tx.send((true, addr.trim().to_string()));
                }
            }
        });
        let mut metrics = None;
        loop {
            let (listening, addr) = rx
                .recv_timeout(Duration::from_secs(60))
                .unwrap_or_else(|_| {
                    panic!(
                        "clothfit {args:?} did not start:\n{}",
                        std::fs::read_to_string(log).unwrap_or_default()
                    )
                });
            if !listening {
                metrics = Some(addr);
                continue;
            }
            return Process {
                child,
                addr,
                metrics,
            };
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Sends a signal (`Signal::SIGSTOP`, …).
    pub fn signal(&self, signal: Signal) {
        let pid = Pid::from_raw(i32::try_from(self.pid()).expect("pid fits"));
        nix::sys::signal::kill(pid, signal).expect("signal sent");
    }

    /// Kills the process at once (SIGKILL) and reaps it.
    pub fn kill(mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        // SIGKILL ends a stopped process too.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A free loopback port (free when asked; good enough for a test's own processes).
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// A coordinator's command line: heartbeats every 200 ms, workers dropped after
/// `worker_timeout_ms`, evaluations moved after `deadline_s`.
pub fn coordinator_args(
    port: u16,
    data: &Path,
    worker_timeout_ms: u64,
    deadline_s: f64,
) -> Vec<String> {
    vec![
        "coordinator".to_string(),
        "--listen".into(),
        format!("127.0.0.1:{port}"),
        "--data".into(),
        path(data),
        "--heartbeat-ms".into(),
        "200".into(),
        "--worker-timeout-ms".into(),
        worker_timeout_ms.to_string(),
        "--eval-deadline-s".into(),
        deadline_s.to_string(),
    ]
}

/// A one-thread worker's command line, registering with the coordinator on `port`.
pub fn worker_args(port: u16) -> Vec<String> {
    [
        "worker",
        "--listen",
        "127.0.0.1:0",
        "--coordinator",
        &format!("http://127.0.0.1:{port}"),
        "--threads",
        "1",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// Starts a process from owned arguments.
pub fn start(args: &[String], log: PathBuf) -> Process {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    Process::start(&args, &log)
}

fn path(p: &Path) -> String {
    p.to_str().expect("utf-8 path").to_string()
}

/// The runtime the service tests drive their clients and in-process servers on.
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime")
}

/// Waits until the log at `path` contains `needle`; fails with `what` after `patience`.
pub async fn wait_for_log(path: &Path, needle: &str, patience: Duration, what: &str) {
    let started = std::time::Instant::now();
    while !std::fs::read_to_string(path)
        .unwrap_or_default()
        .contains(needle)
    {
        assert!(started.elapsed() < patience, "{what}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}
