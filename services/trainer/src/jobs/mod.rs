//! Training jobs run remotely: the paper's four stages behind
//! `tandem.v1.Trainer`. Jobs run one at a time (training takes the machine's
//! cores); each reports progress after every update, can be cancelled, and
//! publishes its model to the registry. Stage II and III read recorded
//! trials from the datastore over gRPC, Stage IV launches its test trials on
//! the orchestrator over gRPC — the paper's "trainer collects data remotely".
//! With a [`Journal`] the jobs outlive the trainer process.

mod context;
mod error;
mod gate;
mod handle;
mod journal;
mod platform;
mod promotion;
mod request;
mod service;
mod stages;
mod status;

use std::collections::HashMap;
use std::panic::AssertUnwindSafe;
use std::sync::{Arc, Mutex, RwLock};
use std::time::Duration;

use futures_util::FutureExt;
use tandem_proto::v1::{Job, JobState};
use tokio::sync::{Notify, Semaphore};

pub use context::{JobContext, Outcome};
pub use error::JobError;
pub use handle::{JobHandle, terminal};
use journal::Entry;
pub use journal::Journal;
pub use platform::{pull_records, run_trial};
pub use promotion::PromotionGate;
pub use service::TrainerService;

/// The jobs by id, in the order they were started.
#[derive(Debug, Default)]
struct Index {
    jobs: RwLock<HashMap<String, Arc<JobHandle>>>,
    order: Mutex<Vec<String>>,
}

impl Index {
    fn get(&self, id: &str) -> Option<Arc<JobHandle>> {
        self.jobs
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .get(id)
            .cloned()
    }

    fn insert(&self, id: String, handle: Arc<JobHandle>) {
        self.jobs
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(id.clone(), handle);
        self.order
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(id);
    }

    /// Every job, oldest first.
    fn handles(&self) -> Vec<Arc<JobHandle>> {
        let order = self.order.lock().unwrap_or_else(|e| e.into_inner()).clone();
        order.iter().filter_map(|id| self.get(id)).collect()
    }
}

/// How often, at most, the journal is rewritten (changes in between are
/// written together).
const JOURNAL_EVERY: Duration = Duration::from_millis(250);

/// Every job of one trainer.
#[derive(Debug)]
pub struct Jobs {
    index: Arc<Index>,
    context: JobContext,
    one_at_a_time: Arc<Semaphore>,
    /// Set when the jobs are kept in a journal.
    dirty: Option<Arc<Notify>>,
}

impl Jobs {
    /// Jobs over `context`, in memory only.
    pub fn new(context: JobContext) -> Self {
        Self {
            index: Arc::default(),
            context,
            one_at_a_time: Arc::new(Semaphore::new(1)),
            dirty: None,
        }
    }

    /// Jobs over `context` kept in `journal`: the jobs a previous trainer
    /// left are listed again (those it did not finish FAILED, with the
    /// reason), and every change is written back. Call within a runtime.
    ///
    /// # Errors
    /// A journal that cannot be read.
    pub fn with_journal(context: JobContext, journal: Journal) -> Result<Self, JobError> {
        let dirty = Arc::new(Notify::new());
        let jobs = Self {
            dirty: Some(Arc::clone(&dirty)),
            ..Self::new(context)
        };
        for entry in journal.load()? {
            let (job, last) = entry.restore();
            let id = job.id.clone();
            let handle = jobs.handle(job);
            handle.restore(last);
            jobs.index.insert(id, handle);
        }
        tokio::spawn(keep(journal, Arc::clone(&jobs.index), Arc::clone(&dirty)));
        // The unfinished jobs' new state goes back at once.
        dirty.notify_one();
        Ok(jobs)
    }

    fn handle(&self, job: Job) -> Arc<JobHandle> {
        Arc::new(JobHandle::new(job, self.dirty.clone()))
    }

    /// A job by id.
    pub fn get(&self, id: &str) -> Option<Arc<JobHandle>> {
        self.index.get(id)
    }

    /// Every job, oldest first.
    pub fn list(&self) -> Vec<Job> {
        self.index.handles().iter().map(|h| h.job()).collect()
    }

    /// Queues a validated job; it runs when the one before it is done.
    pub fn start(&self, request: JobRequest) -> Arc<JobHandle> {
        let id = uuid::Uuid::now_v7().to_string();
        let handle = self.handle(Job {
            id: id.clone(),
            stage: request.stage as i32,
            state: JobState::Queued as i32,
            created: Some(now()),
            ..Job::default()
        });
        self.index.insert(id.clone(), Arc::clone(&handle));
        handle.changed();
        let context = self.context.clone();
        let gate = Arc::clone(&self.one_at_a_time);
        let job = Arc::clone(&handle);
        let span = tracing::info_span!("job", %id, stage = ?request.stage);
        tokio::spawn(tracing::Instrument::instrument(
            async move {
                let Ok(_permit) = gate.acquire_owned().await else {
                    return;
                };
                if job.is_cancelled() {
                    job.update(|j| j.state = JobState::Cancelled as i32);
                    return;
                }
                job.update(|j| j.state = JobState::Running as i32);
                tracing::info!("job started");
                // A bug that panics fails the job instead of leaving it
                // RUNNING forever under its watchers.
                let result = AssertUnwindSafe(stages::run(request, &context, &job))
                    .catch_unwind()
                    .await
                    .unwrap_or_else(|panic| Err(JobError::Panicked(message(&*panic).to_owned())))
                    .map_err(|e| {
                        // The whole chain (file paths included) goes to the
                        // log; watchers read the error's own message.
                        tracing::warn!(error = ?e, "job failed");
                        e.to_string()
                    });
                job.update(|j| match result {
                    _ if job.is_cancelled() => j.state = JobState::Cancelled as i32,
                    Ok(outcome) => {
                        j.state = JobState::Succeeded as i32;
                        j.model_version = outcome.model_version;
                        j.metrics = outcome.metrics.into_iter().collect();
                        j.evaluation = outcome.evaluation;
                    }
                    Err(e) => {
                        j.state = JobState::Failed as i32;
                        j.error = e;
                    }
                });
                tracing::info!(state = ?job.job().state(), "job ended");
                metrics::counter!("tandem_training_jobs_ended_total", "state" => job.job().state().as_str_name())
                    .increment(1);
            },
            span,
        ));
        handle
    }

    /// Asks a job to stop; it ends CANCELLED after its current update.
    pub fn cancel(&self, handle: &JobHandle) {
        handle.cancel();
    }
}

/// The journal's writer: after each change (at most every
/// [`JOURNAL_EVERY`]) every job is written again.
async fn keep(journal: Journal, index: Arc<Index>, dirty: Arc<Notify>) {
    loop {
        dirty.notified().await;
        let entries: Vec<Entry> = index
            .handles()
            .iter()
            .filter_map(|h| h.snapshot())
            .map(|(job, last)| Entry::new(&job, last.as_ref()))
            .collect();
        let writer = journal.clone();
        match tokio::task::spawn_blocking(move || writer.save(&entries)).await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => tracing::warn!(error = %e, "the jobs' journal was not written"),
            Err(e) => tracing::warn!(error = %e, "the jobs' journal writer failed"),
        }
        tokio::time::sleep(JOURNAL_EVERY).await;
    }
}

/// The text of a panic's payload.
fn message(panic: &(dyn std::any::Any + Send)) -> &str {
    panic
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| panic.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("(no message)")
}

fn now() -> prost_types::Timestamp {
    std::time::SystemTime::now().into()
}

pub use request::{EvalConfig, JobRequest, RequestError};
