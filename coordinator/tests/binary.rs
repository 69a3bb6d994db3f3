//! The `clothfit-coordinator` binary as containers run it: the coordinator's flags start a
//! coordinator, and `health` reports it serving while it runs and fails once it is gone.

use std::io::{BufRead, BufReader};
use std::process::{Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_clothfit-coordinator");

fn health(url: &str) -> Output {
    Command::new(BIN)
        .args(["health", url, "--timeout-ms", "5000"])
        .output()
        .expect("clothfit-coordinator runs")
}

#[test]
fn health_follows_a_running_coordinator() {
    let data = tempfile::tempdir().expect("a store directory");
    let mut coordinator = Command::new(BIN)
        .args(["--listen", "127.0.0.1:0", "--data"])
        .arg(data.path())
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("the coordinator starts");
    let stdout = coordinator.stdout.take().expect("piped stdout");
    let addr = BufReader::new(stdout)
        .lines()
        .map_while(Result::ok)
        .find_map(|line| line.strip_prefix("listening on ").map(str::to_string))
        .expect("the coordinator prints its address");
    let url = format!("http://{addr}");

    let up = health(&url);
    let stdout = String::from_utf8_lossy(&up.stdout);
    assert!(up.status.success(), "{up:?}");
    assert_eq!(stdout.trim(), format!("{url}: SERVING"));
    let service = Command::new(BIN)
        .args(["health", &url, "--service", "clothfit.v1.Coordinator"])
        .output()
        .expect("clothfit-coordinator runs");
    assert!(service.status.success(), "{service:?}");

    let _ = coordinator.kill();
    let _ = coordinator.wait();
    let down = health(&url);
    let stderr = String::from_utf8_lossy(&down.stderr);
    assert_eq!(down.status.code(), Some(1), "{down:?}");
    assert!(
        stderr.starts_with(&format!("error: cannot reach {url}")),
        "{stderr}"
    );
}

#[test]
fn without_a_store_it_says_what_is_missing() {
    let out = Command::new(BIN)
        .args(["--listen", "127.0.0.1:0"])
        .output()
        .expect("clothfit-coordinator runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(stderr.contains("--data"), "{stderr}");
}
