//! `clothfit demo`: the whole system on one machine. Synthesises the lift-corner scene, starts
//! a coordinator and worker processes on loopback, submits the scene as a job, follows it,
//! writes the result directory, reports the accuracy against the truth and stops everything.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clothfit_proto as pb;

use crate::args::{ConnectArgs, DemoArgs};
use crate::commands::service::{fit_on, runtime, scene_request, write_result};

/// How long a started process may take to say where it listens.
const START_TIMEOUT: Duration = Duration::from_secs(30);

pub fn run(args: &DemoArgs) -> Result<()> {
    let scene = args.out.join("scene");
    crate::commands::synth::write_printed_scene(&scene, args.resolution, args.frames)?;
    // A store left by an earlier demo would resume its jobs: start clean.
    let store = args.out.join("coordinator");
    if store.exists() {
        std::fs::remove_dir_all(&store)
            .with_context(|| format!("removing the old store {}", store.display()))?;
    }
    let logs = args.out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;

    let mut processes = Processes::default();
    let url = processes.start_cluster(&store, &[], args.workers, &logs)?;
    println!(
        "coordinator at {url}, {} worker processes (logs in {})",
        args.workers,
        logs.display()
    );

    let request = scene_request(
        &scene,
        "demo: lift-corner",
        true,
        pb::JobOptions {
            max_evaluations: Some(args.max_evaluations),
            ..Default::default()
        },
    )?;
    let connect_args = ConnectArgs::plain(url);
    let result = runtime()?.block_on(fit_on(&connect_args, request))?;
    if let Some(job) = result
        .job
        .as_ref()
        .filter(|j| j.state != pb::JobState::Succeeded as i32)
    {
        bail!(
            "the job ended {}: {}",
            clothfit_coordinator::service::state_name(job.state),
            job.message
        );
    }
    let out = args.out.join("result");
    write_result(&out, Some(&scene), &result, args.workers)?;
    println!("result written to {}", out.display());
    Ok(())
}

pub(crate) fn path_arg(path: &Path) -> Result<String> {
    path.to_str()
        .map(str::to_string)
        .with_context(|| format!("{} is not valid UTF-8", path.display()))
}

/// The processes the demo started; all are stopped when it ends, however it ends.
#[derive(Default)]
pub(crate) struct Processes {
    children: Vec<(String, Child)>,
}

impl Processes {
    /// Starts this executable with `args`, logging to `logs/<name>.log`, and waits for its
    /// "listening on ADDR" line; returns ADDR.
    pub(crate) fn start(&mut self, name: &str, args: &[&str], logs: &Path) -> Result<String> {
        let exe = std::env::current_exe().context("finding the clothfit executable")?;
        let log: PathBuf = logs.join(format!("{name}.log"));
        let stderr = File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        let mut child = Command::new(&exe)
            .args(args)
            // The demo's cluster is plain text on loopback: no token, whatever the shell has.
            .env_remove(clothfit_proto::security::flags::TOKEN_ENV)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .with_context(|| format!("starting the {name}"))?;
        let stdout = child
            .stdout
            .take()
            .context("reading the process's output")?;
        self.children.push((name.to_string(), child));
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { return };
                if let Some(addr) = line.strip_prefix("listening on ") {
                    let _ = tx.send(addr.trim().to_string());
                }
            }
        });
        rx.recv_timeout(START_TIMEOUT).with_context(|| {
            format!(
                "the {name} did not start within {START_TIMEOUT:?}; see {}",
                log.display()
            )
        })
    }
}

impl Processes {
    /// Starts a coordinator storing its jobs in `store` (with `coordinator_flags` besides)
    /// and `workers` one-thread workers registered with it; returns the coordinator's URL.
    pub(crate) fn start_cluster(
        &mut self,
        store: &Path,
        coordinator_flags: &[&str],
        workers: u32,
        logs: &Path,
    ) -> Result<String> {
        let store = path_arg(store)?;
        let mut args = vec!["coordinator", "--listen", "127.0.0.1:0", "--data", &store];
        args.extend_from_slice(coordinator_flags);
        let url = format!("http://{}", self.start("coordinator", &args, logs)?);
        for k in 0..workers {
            self.start(
                &format!("worker-{k}"),
                &[
                    "worker",
                    "--listen",
                    "127.0.0.1:0",
                    "--coordinator",
                    &url,
                    "--threads",
                    "1",
                ],
                logs,
            )?;
        }
        Ok(url)
    }

    /// The process id of the process started as `name`.
    pub(crate) fn pid(&self, name: &str) -> Option<u32> {
        self.children
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, c)| c.id())
    }
}

impl Drop for Processes {
    fn drop(&mut self) {
        for (name, child) in &mut self.children {
            if let Err(e) = child.kill() {
                tracing::debug!("stopping the {name}: {e}");
            }
            let _ = child.wait();
        }
    }
}
