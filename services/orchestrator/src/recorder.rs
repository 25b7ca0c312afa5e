//! Writing trials to the datastore off the step path.
//!
//! Trials hand their records to one writer task through a bounded queue (a
//! trial waits when the database falls behind, so nothing is dropped); the
//! writer commits whatever has queued up as one transaction, so 256 trials
//! stepping at once cost a few commits, not thousands. Order is kept: a
//! trial's end is written after its steps (its row is written by
//! `StartTrial` itself, before any step). A failed
//! write is retried; when the queue closes (shutdown), the writer drains it
//! before returning.

use std::time::Duration;

use tandem_env::EpisodeMetrics;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;

use crate::datastore::{Datastore, DatastoreError, StepRow};

/// One write.
#[derive(Debug)]
pub enum Record {
    /// A step.
    Step(Box<StepRow>),
    /// A trial ended.
    End {
        /// The trial.
        id: String,
        /// When.
        ended_us: i64,
        /// How.
        outcome: String,
        /// Its metrics.
        metrics: EpisodeMetrics,
    },
    /// Everything before this is written; then the writer stops.
    Close,
}

/// Records queued before trials wait.
const QUEUE: usize = 16_384;
/// Most records in one transaction.
const BATCH: usize = 4096;
/// Attempts per write before it is given up (logged as an error).
const ATTEMPTS: u32 = 5;

/// The trials' handle to the writer.
#[derive(Debug, Clone)]
pub struct Recorder {
    queue: mpsc::Sender<Record>,
    committed: watch::Receiver<u64>,
}

impl Recorder {
    /// Starts the writer over `store`; the handle resolves once every
    /// record queued before the last [`Recorder`] was dropped is written.
    pub fn start(store: Datastore) -> (Self, JoinHandle<()>) {
        let (queue, rx) = mpsc::channel(QUEUE);
        let (commits, committed) = watch::channel(0);
        let writer = tokio::spawn(write(store, rx, commits));
        (Self { queue, committed }, writer)
    }

    /// Queues a record (waits while the queue is full).
    pub async fn send(&self, record: Record) {
        if self.queue.send(record).await.is_err() {
            tracing::error!("the datastore writer has stopped; a record was not written");
        }
    }

    /// Writes everything queued so far and stops the writer (at shutdown,
    /// after the trials have ended); `writer` is the handle from
    /// [`Recorder::start`].
    pub async fn close(&self, writer: JoinHandle<()>) {
        let _ = self.queue.send(Record::Close).await;
        if let Err(e) = writer.await {
            tracing::error!(error = %e, "the datastore writer failed");
        }
    }

    /// Changes after every commit (for readers following running trials).
    pub fn commits(&self) -> watch::Receiver<u64> {
        self.committed.clone()
    }
}

async fn write(store: Datastore, mut rx: mpsc::Receiver<Record>, commits: watch::Sender<u64>) {
    let mut batch = Vec::with_capacity(BATCH);
    while rx.recv_many(&mut batch, BATCH).await > 0 {
        let mut steps = Vec::new();
        for record in batch.drain(..) {
            match record {
                Record::Step(step) => steps.push(*step),
                Record::Close => {
                    flush(&store, &mut steps).await;
                    commits.send_modify(|n| *n += 1);
                    return;
                }
                other => {
                    flush(&store, &mut steps).await;
                    retry("trial", || apply(&store, &other)).await;
                }
            }
        }
        flush(&store, &mut steps).await;
        commits.send_modify(|n| *n += 1);
    }
}

async fn flush(store: &Datastore, steps: &mut Vec<StepRow>) {
    if !steps.is_empty() {
        retry("steps", || store.append_steps(steps)).await;
        steps.clear();
    }
}

async fn apply(store: &Datastore, record: &Record) -> Result<(), DatastoreError> {
    match record {
        Record::End {
            id,
            ended_us,
            outcome,
            metrics,
        } => store.end_trial(id, *ended_us, outcome, metrics).await,
        Record::Step(step) => store.append_steps(std::slice::from_ref(step)).await,
        Record::Close => Ok(()),
    }
}

async fn retry<F, Fut>(what: &str, mut attempt: F)
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<(), DatastoreError>>,
{
    let mut delay = Duration::from_millis(50);
    for n in 1..=ATTEMPTS {
        match attempt().await {
            Ok(()) => return,
            // A conflict will not go away by retrying.
            Err(e @ DatastoreError::Conflict(_)) => {
                tracing::error!(what, error = %e, "datastore write refused");
                return;
            }
            Err(e) if n == ATTEMPTS => {
                tracing::error!(what, error = %e, "datastore write failed; giving up");
            }
            Err(e) => {
                tracing::warn!(what, error = %e, attempt = n, "datastore write failed; retrying");
                tokio::time::sleep(delay).await;
                delay *= 2;
            }
        }
    }
}
