//! The jobs' journal: every job and its latest progress in a JSON file
//! beside the registry, rewritten (atomically) as they change, so a trainer
//! that is killed or crashes does not forget its jobs. When the next trainer
//! opens the journal, a job that was queued or running is marked FAILED
//! with the reason: a training run is not resumed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tandem_proto::v1::{Evaluation, Job, JobProgress, JobState};

use super::error::JobError;
use super::handle::terminal;

/// One job as the journal keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    id: String,
    stage: i32,
    state: i32,
    created_s: i64,
    created_ns: i32,
    model_version: String,
    error: String,
    metrics: BTreeMap<String, f64>,
    /// The published candidate against the live version.
    #[serde(default)]
    evaluation: Option<Evaluation>,
    /// The latest progress report: step, total steps, mean reward.
    progress: Option<(u64, u64, f64)>,
    /// Its greedy checkpoint, when it carried one (Stage III): ΣR1, success
    /// rate, ΣR1 against the optimum.
    #[serde(default)]
    checkpoint: Option<(f64, f64, f64)>,
}

impl Entry {
    /// A job and its latest progress report.
    pub fn new(job: &Job, last: Option<&JobProgress>) -> Self {
        let created = job.created.unwrap_or_default();
        Self {
            id: job.id.clone(),
            stage: job.stage,
            state: job.state,
            created_s: created.seconds,
            created_ns: created.nanos,
            model_version: job.model_version.clone(),
            error: job.error.clone(),
            metrics: job.metrics.clone().into_iter().collect(),
            evaluation: job.evaluation.clone(),
            progress: last.map(|p| (p.step, p.total_steps, p.mean_reward)),
            checkpoint: last.and_then(|p| {
                Some((
                    p.checkpoint_r1?,
                    p.checkpoint_success?,
                    p.checkpoint_r1_ratio?,
                ))
            }),
        }
    }

    /// The job, and its latest progress report.
    pub fn restore(self) -> (Job, Option<JobProgress>) {
        let job = Job {
            id: self.id,
            stage: self.stage,
            state: self.state,
            created: Some(prost_types::Timestamp {
                seconds: self.created_s,
                nanos: self.created_ns,
            }),
            model_version: self.model_version,
            error: self.error,
            metrics: self.metrics.into_iter().collect(),
            evaluation: self.evaluation,
        };
        let checkpoint = self.checkpoint;
        let last = self
            .progress
            .map(|(step, total_steps, mean_reward)| JobProgress {
                job_id: job.id.clone(),
                step,
                total_steps,
                mean_reward,
                state: job.state,
                checkpoint_r1: checkpoint.map(|c| c.0),
                checkpoint_success: checkpoint.map(|c| c.1),
                checkpoint_r1_ratio: checkpoint.map(|c| c.2),
                ..JobProgress::default()
            });
        (job, last)
    }

    /// Marks a job the previous trainer left unfinished FAILED, saying why.
    fn interrupted(mut self) -> Self {
        let state = JobState::try_from(self.state).unwrap_or_default();
        if !terminal(state) {
            let was = if state == JobState::Queued {
                "queued"
            } else {
                "running"
            };
            self.state = JobState::Failed as i32;
            self.error = format!(
                "the trainer stopped while the job was {was} (killed or crashed); start it again"
            );
        }
        self
    }
}

/// Where the journal lives.
#[derive(Debug, Clone)]
pub struct Journal {
    path: PathBuf,
}

impl Journal {
    /// The journal at `path`.
    pub fn new(path: PathBuf) -> Self {
        Self { path }
    }

    /// The journal's file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The jobs a previous trainer left, unfinished ones marked FAILED
    /// (none when there is no journal yet).
    ///
    /// # Errors
    /// A journal that cannot be read or parsed.
    pub fn load(&self) -> Result<Vec<Entry>, JobError> {
        let text = match std::fs::read_to_string(&self.path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(self.error(e.to_string())),
        };
        let entries: Vec<Entry> =
            serde_json::from_str(&text).map_err(|e| self.error(e.to_string()))?;
        Ok(entries.into_iter().map(Entry::interrupted).collect())
    }

    /// Replaces the journal with `entries` (written beside, then renamed: a
    /// crash leaves the old journal or the new one, never half of one).
    ///
    /// # Errors
    /// The file system's error.
    pub fn save(&self, entries: &[Entry]) -> Result<(), JobError> {
        let text = serde_json::to_string(entries).map_err(|e| self.error(e.to_string()))?;
        let partial = self.path.with_extension("json.partial");
        std::fs::write(&partial, text).map_err(|e| self.error(e.to_string()))?;
        std::fs::rename(&partial, &self.path).map_err(|e| self.error(e.to_string()))
    }

    fn error(&self, detail: String) -> JobError {
        JobError::Journal(format!("{}: {detail}", self.path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job(id: &str, state: JobState) -> Job {
        Job {
            id: id.to_owned(),
            stage: 1,
            state: state as i32,
            created: Some(prost_types::Timestamp {
                seconds: 1_700_000_000,
                nanos: 5,
            }),
            model_version: "pretrain:2".into(),
            error: String::new(),
            metrics: [("success".to_owned(), 0.5)].into_iter().collect(),
            evaluation: Some(Evaluation {
                metric: "return_ratio".into(),
                candidate: 0.5,
                live_version: 1,
                live: 0.75,
                promoted: false,
                verdict: "does not beat".into(),
            }),
        }
    }

    #[test]
    fn jobs_survive_a_restart_and_unfinished_ones_fail_with_the_reason() {
        let dir = tempfile::tempdir().unwrap();
        let journal = Journal::new(dir.path().join("jobs.json"));
        assert!(journal.load().unwrap().is_empty(), "no journal yet");
        let progress = JobProgress {
            step: 4096,
            total_steps: 3_000_000,
            mean_reward: -12.5,
            checkpoint_r1: Some(531.5),
            checkpoint_success: Some(0.99),
            checkpoint_r1_ratio: Some(0.97),
            ..JobProgress::default()
        };
        let done = job("a", JobState::Succeeded);
        let running = job("b", JobState::Running);
        let queued = job("c", JobState::Queued);
        journal
            .save(&[
                Entry::new(&done, None),
                Entry::new(&running, Some(&progress)),
                Entry::new(&queued, None),
            ])
            .unwrap();
        let back: Vec<(Job, Option<JobProgress>)> = journal
            .load()
            .unwrap()
            .into_iter()
            .map(Entry::restore)
            .collect();
        assert_eq!(back[0].0, done, "a finished job is kept as it was");
        assert_eq!(back[1].0.state(), JobState::Failed);
        assert!(
            back[1].0.error.contains("while the job was running"),
            "{}",
            back[1].0.error
        );
        let last = back[1].1.as_ref().expect("its latest progress");
        assert_eq!((last.step, last.total_steps), (4096, 3_000_000));
        assert_eq!(
            (
                last.checkpoint_r1,
                last.checkpoint_success,
                last.checkpoint_r1_ratio
            ),
            (Some(531.5), Some(0.99), Some(0.97)),
            "its checkpoint too"
        );
        assert_eq!(back[2].0.state(), JobState::Failed);
        assert!(back[2].0.error.contains("queued"));
        // A damaged journal is an error, not an empty list.
        std::fs::write(journal.path(), "{not json").unwrap();
        assert!(journal.load().is_err());
    }
}
