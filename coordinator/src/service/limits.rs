//! What one coordinator accepts: bounds on a submitted scene's size, on the jobs it runs at
//! once and on the candidates each job keeps queued, so that load shows up as
//! `ResourceExhausted` answers (or as a job waiting its turn) rather than as unbounded memory.

use std::sync::Arc;

use clothfit_proto as pb;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tonic::Status;

const MIB: f64 = (1u64 << 20) as f64;

/// The coordinator's limits. The flag each one comes from is named in the errors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Largest submitted scene (silhouettes + files + `scene.toml`), bytes (`--max-scene-mib`,
    /// default 128 MiB). Raising it lets bigger scenes in; the coordinator keeps a live job's
    /// scene in memory, so memory grows with it.
    pub max_scene_bytes: u64,
    /// Most jobs unfinished at once (`--max-jobs`, default 64). Jobs resumed after a restart
    /// count too but are never refused.
    pub max_jobs: usize,
    /// Most candidates one job keeps queued for the workers (`--max-queued`, default 64). A
    /// job with more to evaluate waits until some start; lowering it holds back memory, not
    /// work.
    pub max_queued: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_scene_bytes: 128 << 20,
            max_jobs: 64,
            max_queued: 64,
        }
    }
}

/// The bytes a scene bundle carries: silhouettes, files and `scene.toml`.
pub fn scene_bytes(bundle: &pb::SceneBundle) -> u64 {
    let silhouettes: usize = bundle.silhouettes.iter().map(|s| s.png.len()).sum();
    let files: usize = bundle.files.iter().map(|f| f.content.len()).sum();
    (silhouettes + files + bundle.scene_toml.len()) as u64
}

impl Limits {
    /// Refuses a scene over `--max-scene-mib`; cheap, so it runs before the scene is decoded.
    pub fn check_scene(&self, bundle: &pb::SceneBundle) -> Result<(), Status> {
        let bytes = scene_bytes(bundle);
        if bytes > self.max_scene_bytes {
            return Err(Status::resource_exhausted(format!(
                "scene is {:.1} MiB, over --max-scene-mib {}",
                bytes as f64 / MIB,
                mib(self.max_scene_bytes)
            )));
        }
        Ok(())
    }
}

/// `bytes` in MiB as a flag value: whole when it is whole.
fn mib(bytes: u64) -> String {
    if bytes.is_multiple_of(1 << 20) {
        (bytes >> 20).to_string()
    } else {
        format!("{:.3}", bytes as f64 / MIB)
    }
}

/// The slots of unfinished jobs: a job holds one from its submission until it finishes.
pub struct JobSlots {
    slots: Arc<Semaphore>,
    max: usize,
}

impl JobSlots {
    pub fn new(max: usize) -> JobSlots {
        JobSlots {
            slots: Arc::new(Semaphore::new(max)),
            max,
        }
    }

    /// A slot for a new job, or `ResourceExhausted` naming `--max-jobs` when all are taken.
    pub fn admit(&self) -> Result<OwnedSemaphorePermit, Status> {
        Arc::clone(&self.slots).try_acquire_owned().map_err(|_| {
            Status::resource_exhausted(format!(
                "{} jobs are unfinished, at --max-jobs {}; retry once one finishes",
                self.max, self.max
            ))
        })
    }

    /// A slot for a job resumed after a restart, if one is free: an accepted job is never
    /// refused, but it still counts against new ones.
    pub fn resume(&self) -> Option<OwnedSemaphorePermit> {
        Arc::clone(&self.slots).try_acquire_owned().ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bundle(png: usize, file: usize, toml: usize) -> pb::SceneBundle {
        pb::SceneBundle {
            scene_toml: "x".repeat(toml),
            silhouettes: vec![pb::Silhouette {
                png: vec![0; png],
                ..Default::default()
            }],
            files: vec![pb::SceneFile {
                content: vec![0; file],
                ..Default::default()
            }],
        }
    }

    #[test]
    fn scene_size_counts_every_part_and_names_the_flag() {
        assert_eq!(scene_bytes(&bundle(10, 20, 3)), 33);
        let limits = Limits {
            max_scene_bytes: 1 << 20,
            ..Limits::default()
        };
        assert!(limits.check_scene(&bundle(1 << 19, 1 << 19, 0)).is_ok());
        let e = limits
            .check_scene(&bundle(1 << 20, 1 << 19, 1))
            .expect_err("over the limit");
        assert_eq!(e.code(), tonic::Code::ResourceExhausted);
        assert_eq!(e.message(), "scene is 1.5 MiB, over --max-scene-mib 1");
    }

    #[test]
    fn job_slots_refuse_new_jobs_but_not_resumed_ones() {
        let slots = JobSlots::new(1);
        let first = slots.admit().expect("a free slot");
        let e = slots.admit().expect_err("no slot left");
        assert_eq!(e.code(), tonic::Code::ResourceExhausted);
        assert!(e.message().contains("--max-jobs 1"), "{}", e.message());
        assert!(slots.resume().is_none());
        drop(first);
        assert!(slots.admit().is_ok());
    }
}
