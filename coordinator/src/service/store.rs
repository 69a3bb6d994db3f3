//! The coordinator's durable state in an embedded database (redb): jobs, their scenes, every
//! trial they completed (the checkpoint a restarted coordinator resumes from) and results.

use std::path::Path;

use prost::Message;
use redb::backends::InMemoryBackend;
use redb::{Database, ReadableTable, TableDefinition};

use clothfit_proto as pb;

const JOBS: TableDefinition<&str, &[u8]> = TableDefinition::new("jobs");
const SCENES: TableDefinition<&str, &[u8]> = TableDefinition::new("scenes");
/// (job id, trial key) → encoded `CandidateResult`.
const TRIALS: TableDefinition<(&str, &str), &[u8]> = TableDefinition::new("trials");
const RESULTS: TableDefinition<&str, &[u8]> = TableDefinition::new("results");

/// Why the store failed.
#[derive(Debug, thiserror::Error)]
#[error("the job store failed: {0}")]
pub struct StoreError(String);

fn fail(e: impl std::fmt::Display) -> StoreError {
    StoreError(e.to_string())
}

/// The job store. Every write is one committed transaction, so a crash loses nothing that
/// a call returned from.
pub struct Store {
    db: Database,
}

impl Store {
    /// Opens (or creates) the store at `path`.
    pub fn open(path: &Path) -> Result<Store, StoreError> {
        let db =
            Database::create(path).map_err(|e| StoreError(format!("{}: {e}", path.display())))?;
        Store::init(db)
    }

    /// A store that lives in memory only (an embedded coordinator).
    pub fn in_memory() -> Result<Store, StoreError> {
        let db = Database::builder()
            .create_with_backend(InMemoryBackend::new())
            .map_err(fail)?;
        Store::init(db)
    }

    fn init(db: Database) -> Result<Store, StoreError> {
        let tx = db.begin_write().map_err(fail)?;
        tx.open_table(JOBS).map_err(fail)?;
        tx.open_table(SCENES).map_err(fail)?;
        tx.open_table(TRIALS).map_err(fail)?;
        tx.open_table(RESULTS).map_err(fail)?;
        tx.commit().map_err(fail)?;
        Ok(Store { db })
    }

    pub fn put_job(&self, job: &pb::StoredJob) -> Result<(), StoreError> {
        self.put(
            JOBS,
            job.job.as_ref().map_or("", |j| &j.id),
            &job.encode_to_vec(),
        )
    }

    pub fn job(&self, id: &str) -> Result<Option<pb::StoredJob>, StoreError> {
        self.get(JOBS, id)
    }

    pub fn jobs(&self) -> Result<Vec<pb::StoredJob>, StoreError> {
        let tx = self.db.begin_read().map_err(fail)?;
        let table = tx.open_table(JOBS).map_err(fail)?;
        let mut jobs = Vec::new();
        for row in table.iter().map_err(fail)? {
            let (_, value) = row.map_err(fail)?;
            jobs.push(pb::StoredJob::decode(value.value()).map_err(fail)?);
        }
        Ok(jobs)
    }

    pub fn put_scene(&self, id: &str, scene: &pb::SceneBundle) -> Result<(), StoreError> {
        self.put(SCENES, id, &scene.encode_to_vec())
    }

    pub fn scene(&self, id: &str) -> Result<Option<pb::SceneBundle>, StoreError> {
        self.get(SCENES, id)
    }

    pub fn put_trial(
        &self,
        job: &str,
        key: &str,
        result: &pb::CandidateResult,
    ) -> Result<(), StoreError> {
        let tx = self.db.begin_write().map_err(fail)?;
        tx.open_table(TRIALS)
            .map_err(fail)?
            .insert((job, key), result.encode_to_vec().as_slice())
            .map_err(fail)?;
        tx.commit().map_err(fail)
    }

    pub fn trial(&self, job: &str, key: &str) -> Result<Option<pb::CandidateResult>, StoreError> {
        let tx = self.db.begin_read().map_err(fail)?;
        let table = tx.open_table(TRIALS).map_err(fail)?;
        let value = table.get((job, key)).map_err(fail)?;
        value
            .map(|v| pb::CandidateResult::decode(v.value()).map_err(fail))
            .transpose()
    }

    pub fn put_result(&self, job: &str, result: &pb::FitResult) -> Result<(), StoreError> {
        self.put(RESULTS, job, &result.encode_to_vec())
    }

    pub fn result(&self, job: &str) -> Result<Option<pb::FitResult>, StoreError> {
        self.get(RESULTS, job)
    }

    fn put(
        &self,
        table: TableDefinition<&str, &[u8]>,
        key: &str,
        value: &[u8],
    ) -> Result<(), StoreError> {
        let tx = self.db.begin_write().map_err(fail)?;
        tx.open_table(table)
            .map_err(fail)?
            .insert(key, value)
            .map_err(fail)?;
        tx.commit().map_err(fail)
    }

    fn get<M: Message + Default>(
        &self,
        table: TableDefinition<&str, &[u8]>,
        key: &str,
    ) -> Result<Option<M>, StoreError> {
        let tx = self.db.begin_read().map_err(fail)?;
        let table = tx.open_table(table).map_err(fail)?;
        let value = table.get(key).map_err(fail)?;
        value
            .map(|v| M::decode(v.value()).map_err(fail))
            .transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jobs_and_trials_survive_reopening() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("store.redb");
        let job = pb::StoredJob {
            job: Some(pb::Job {
                id: "j1".into(),
                ..Default::default()
            }),
            options: None,
            scene_id: "s".into(),
        };
        let result = pb::CandidateResult {
            id: 3,
            total_error: 1.5,
            ..Default::default()
        };
        {
            let store = Store::open(&path).expect("open");
            store.put_job(&job).expect("put job");
            store.put_trial("j1", "k", &result).expect("put trial");
        }
        let store = Store::open(&path).expect("reopen");
        assert_eq!(store.job("j1").expect("read"), Some(job));
        assert_eq!(store.jobs().expect("list").len(), 1);
        assert_eq!(store.trial("j1", "k").expect("read"), Some(result));
        assert_eq!(store.trial("j1", "other").expect("read"), None);
        assert_eq!(store.job("nope").expect("read"), None);
    }
}
