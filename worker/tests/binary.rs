//! The `clothfit-worker` binary as containers run it: the worker's flags start a worker, and
//! `health` reports it serving while it runs and fails once it is gone.

use std::io::{BufRead, BufReader};
use std::process::{Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_clothfit-worker");

fn health(url: &str) -> Output {
    Command::new(BIN)
        .args(["health", url, "--timeout-ms", "5000"])
        .output()
        .expect("clothfit-worker runs")
}

#[test]
fn health_follows_a_running_worker() {
    let mut worker = Command::new(BIN)
        .args(["--listen", "127.0.0.1:0", "--threads", "1"])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("the worker starts");
    let stdout = worker.stdout.take().expect("piped stdout");
    let addr = BufReader::new(stdout)
        .lines()
        .map_while(Result::ok)
        .find_map(|line| line.strip_prefix("listening on ").map(str::to_string))
        .expect("the worker prints its address");
    let url = format!("http://{addr}");

    let up = health(&url);
    let stdout = String::from_utf8_lossy(&up.stdout);
    assert!(up.status.success(), "{up:?}");
    assert_eq!(stdout.trim(), format!("{url}: SERVING"));

    let _ = worker.kill();
    let _ = worker.wait();
    let down = health(&url);
    let stderr = String::from_utf8_lossy(&down.stderr);
    assert_eq!(down.status.code(), Some(1), "{down:?}");
    assert!(
        stderr.starts_with(&format!("error: cannot reach {url}")),
        "{stderr}"
    );
}

#[test]
fn health_rejects_a_bad_url() {
    let out = health("not a url");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(
        stderr.contains("\"not a url\" is not a usable URL"),
        "{stderr}"
    );
}
