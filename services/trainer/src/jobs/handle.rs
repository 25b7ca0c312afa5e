//! One training job as its watchers see it: its record and progress
//! curve, cancellation, and the change signal its watchers and the journal
//! follow.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use tandem_proto::v1::{Job, JobProgress, JobState};
use tokio::sync::{Notify, watch};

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
    /// Tells the journal's writer that something changed.
    dirty: Option<Arc<Notify>>,
}

impl JobHandle {
    /// The handle of `job`, telling `dirty` (a journal's writer) of every
    /// change.
    pub(super) fn new(job: Job, dirty: Option<Arc<Notify>>) -> Self {
        Self {
            record: Mutex::new(Record {
                job: Some(job),
                curve: Vec::new(),
            }),
            changed: watch::channel(0).0,
            cancelled: AtomicBool::new(false),
            dirty,
        }
    }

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

    /// Asks the job to stop (see [`super::Jobs::cancel`]).
    pub(super) fn cancel(&self) {
        self.cancelled.store(true, Ordering::Release);
        self.changed.send_modify(|n| *n += 1);
    }

    /// Changes the job's record and tells its watchers.
    pub(super) fn update(&self, f: impl FnOnce(&mut Job)) {
        {
            let mut r = self.lock();
            if let Some(job) = r.job.as_mut() {
                f(job);
            }
        }
        self.changed();
    }

    /// Tells the job's watchers (and the journal's writer) of a change.
    pub(super) fn changed(&self) {
        self.changed.send_modify(|n| *n += 1);
        if let Some(dirty) = &self.dirty {
            dirty.notify_one();
        }
    }

    /// The job and its last progress report, for the journal (`None`
    /// before it has a record).
    pub(super) fn snapshot(&self) -> Option<(Job, Option<JobProgress>)> {
        let r = self.lock();
        r.job.clone().map(|job| (job, r.curve.last().cloned()))
    }

    /// Puts back the last progress report a journal kept.
    pub(super) fn restore(&self, last: Option<JobProgress>) {
        self.lock().curve.extend(last);
    }

    /// Adds a progress report.
    pub fn report(&self, mut p: JobProgress) {
        {
            let mut r = self.lock();
            let job = r.job.clone().unwrap_or_default();
            // The running job's latest figures, by stage (one job at a time).
            let stage = job.stage().as_str_name();
            p.job_id = job.id;
            p.state = job.state;
            metrics::gauge!("tandem_training_spr", "stage" => stage).set(p.spr);
            metrics::gauge!("tandem_training_mean_reward", "stage" => stage).set(p.mean_reward);
            metrics::gauge!("tandem_training_loss", "stage" => stage).set(p.loss);
            metrics::gauge!("tandem_training_step", "stage" => stage).set(p.step as f64);
            r.curve.push(p);
        }
        self.changed();
    }
}

/// Whether a state is final.
pub fn terminal(state: JobState) -> bool {
    matches!(
        state,
        JobState::Succeeded | JobState::Failed | JobState::Cancelled
    )
}
