//! Training jobs run remotely: the paper's four stages behind
//! `tandem.v1.Trainer`. Jobs run one at a time (training takes the machine's
//! cores); each reports progress after every update, can be cancelled, and
//! publishes its model to the registry. Stage II and III read recorded
//! trials from the datastore over gRPC, Stage IV launches its test trials on
//! the orchestrator over gRPC — the paper's "trainer collects data remotely".

mod error;
mod platform;
mod request;
mod service;
mod stages;

use std::collections::{BTreeMap, HashMap};
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, RwLock};

use futures_util::FutureExt;
use tandem_proto::v1::{Job, JobProgress, JobState};
use tandem_serving::auth::AuthChannel;
use tokio::sync::{Semaphore, watch};

use tandem_registry::Registry;

pub use error::JobError;
pub use platform::{pull_records, run_trial};
pub use service::TrainerService;

/// What a job reports.
#[derive(Debug, Default)]
struct Record {
    job: Option<Job>,
    curve: Vec<JobProgress>,
}

/// One job.
#[derive(Debug)]
pub struct JobHandle {
    record: Mutex<Record>,
    changed: watch::Sender<u64>,
    cancelled: AtomicBool,
}

impl JobHandle {
    fn lock(&self) -> std::sync::MutexGuard<'_, Record> {
        self.record.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The job now.
    pub fn job(&self) -> Job {
        self.lock().job.clone().unwrap_or_default()
    }

    /// Progress reports from `from` on, and whether the job is over.
    pub fn curve_since(&self, from: usize) -> (Vec<JobProgress>, bool) {
        let r = self.lock();
        let over = r.job.as_ref().is_some_and(|j| terminal(j.state()));
        (r.curve.get(from..).unwrap_or_default().to_vec(), over)
    }

    /// Changes with every report.
    pub fn subscribe(&self) -> watch::Receiver<u64> {
        self.changed.subscribe()
    }

    /// Whether cancellation was asked for.
    pub fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::Acquire)
    }

    fn update(&self, f: impl FnOnce(&mut Job)) {
        {
            let mut r = self.lock();
            if let Some(job) = r.job.as_mut() {
                f(job);
            }
        }
        self.changed.send_modify(|n| *n += 1);
    }

    /// Adds a progress report.
    pub fn report(&self, mut p: JobProgress) {
        {
            let mut r = self.lock();
            let job = r.job.clone().unwrap_or_default();
            p.job_id = job.id;
            p.state = job.state;
            r.curve.push(p);
        }
        self.changed.send_modify(|n| *n += 1);
    }
}

/// Whether a state is final.
pub fn terminal(state: JobState) -> bool {
    matches!(
        state,
        JobState::Succeeded | JobState::Failed | JobState::Cancelled
    )
}

/// Where jobs read from and publish to.
#[derive(Debug, Clone)]
pub struct JobContext {
    /// The model registry (in this process).
    pub registry: Arc<Registry>,
    /// The orchestrator (and its datastore service), for Stages II–IV.
    pub orchestrator: Option<AuthChannel>,
}

/// Every job of one trainer.
#[derive(Debug)]
pub struct Jobs {
    jobs: RwLock<HashMap<String, Arc<JobHandle>>>,
    order: Mutex<Vec<String>>,
    context: JobContext,
    one_at_a_time: Arc<Semaphore>,
}

/// What a finished stage hands back.
#[derive(Debug, Default)]
pub struct Outcome {
    /// The published `name:version`, if one.
    pub model_version: String,
    /// Final metrics.
    pub metrics: BTreeMap<String, f64>,
}

impl Jobs {
    /// Jobs over `context`.
    pub fn new(context: JobContext) -> Self {
        Self {
            jobs: RwLock::new(HashMap::new()),
            order: Mutex::new(Vec::new()),
            context,
            one_at_a_time: Arc::new(Semaphore::new(1)),
        }
    }

    /// A job by id.
    pub fn get(&self, id: &str) -> Option<Arc<JobHandle>> {
        self.jobs
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .get(id)
            .cloned()
    }

    /// Every job, oldest first.
    pub fn list(&self) -> Vec<Job> {
        let order = self.order.lock().unwrap_or_else(|e| e.into_inner()).clone();
        order
            .iter()
            .filter_map(|id| self.get(id))
            .map(|h| h.job())
            .collect()
    }

    /// Queues a validated job; it runs when the one before it is done.
    pub fn start(&self, request: JobRequest) -> Arc<JobHandle> {
        let id = uuid::Uuid::now_v7().to_string();
        let handle = Arc::new(JobHandle {
            record: Mutex::new(Record {
                job: Some(Job {
                    id: id.clone(),
                    stage: request.stage as i32,
                    state: JobState::Queued as i32,
                    created: Some(now()),
                    ..Job::default()
                }),
                curve: Vec::new(),
            }),
            changed: watch::channel(0).0,
            cancelled: AtomicBool::new(false),
        });
        self.jobs
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(id.clone(), Arc::clone(&handle));
        self.order
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(id.clone());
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
                    }
                    Err(e) => {
                        j.state = JobState::Failed as i32;
                        j.error = e;
                    }
                });
                tracing::info!(state = ?job.job().state(), "job ended");
            },
            span,
        ));
        handle
    }

    /// Asks a job to stop; it ends CANCELLED after its current update.
    pub fn cancel(&self, handle: &JobHandle) {
        handle.cancelled.store(true, Ordering::Release);
        handle.changed.send_modify(|n| *n += 1);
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
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    prost_types::Timestamp {
        seconds: d.as_secs() as i64,
        nanos: d.subsec_nanos() as i32,
    }
}

pub use request::{EvalConfig, JobRequest};
