//! Writing trials to the datastore off the step path.
//!
//! Trials hand their records to one writer task through a bounded queue (a
//! trial waits when the database falls behind, so nothing is dropped); the
//! writer commits whatever has queued up as one transaction — new trial
//! rows, then steps, then ends — so 256 trials stepping at once cost a few
//! commits, not thousands, and every write goes through one connection
//! (SQLite has one write lock: trial rows written beside the writer waited
//! behind it). Order is kept: `StartTrial` waits until its trial's row is
//! committed, before any step; a trial's end is written with or after its
//! steps. A write the database fails is retried until it is back (for up
//! to [`OUTAGE`], the trials waiting on the full queue meanwhile), under the
//! same batch id, so a retry of a batch whose commit went through (its
//! answer lost with the connection) is found done, never written twice nor
//! taken for a conflict; a refused batch is written again trial by trial; a
//! batch refused by the lease's fence (another orchestrator took this one's
//! trials over) is not written at all; when the queue closes
//! (shutdown), the writer drains it before returning. For each trial it is
//! asked to [`Recorder::track`], the writer says how many of its steps are
//! committed (what a watcher may count on after a crash).

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::{mpsc, oneshot, watch};
use tokio::task::JoinHandle;

use crate::{Datastore, DatastoreError, StepRow, TrialEnd, TrialRow, Written, retry};

/// One write.
#[derive(Debug)]
pub enum Record {
    /// A new trial; the sender learns once it is committed.
    Trial(Box<TrialRow>, oneshot::Sender<Result<(), DatastoreError>>),
    /// A step.
    Step(Box<StepRow>),
    /// A trial ended.
    End(TrialEnd),
    /// The sender learns once everything queued before this is committed
    /// (`true`), or was not all written (`false`).
    Flush(oneshot::Sender<bool>),
    /// Everything before this is written; then the writer stops.
    Close,
}

/// Records queued before trials wait.
const QUEUE: usize = 16_384;
/// Most records in one transaction.
const BATCH: usize = 4096;
/// How long the database may fail a write before the write is given up
/// (logged as an error): an outage shorter than this loses nothing. The
/// queue fills meanwhile and trials wait on it (backpressure), so nothing
/// is dropped in between.
pub const OUTAGE: Duration = Duration::from_secs(300);

/// How many steps of each tracked trial are committed.
type Durable = Arc<Mutex<HashMap<String, watch::Sender<u32>>>>;

/// The trials' handle to the writer.
#[derive(Debug, Clone)]
pub struct Recorder {
    queue: mpsc::Sender<Record>,
    committed: watch::Receiver<u64>,
    durable: Durable,
}

impl Recorder {
    /// Starts the writer over `store`; the handle resolves once every
    /// record queued before the last [`Recorder`] was dropped is written.
    pub fn start(store: Datastore) -> (Self, JoinHandle<()>) {
        let (queue, rx) = mpsc::channel(QUEUE);
        let (commits, committed) = watch::channel(0);
        let durable = Durable::default();
        let writer = tokio::spawn(write(store, rx, commits, Arc::clone(&durable)));
        let recorder = Self {
            queue,
            committed,
            durable,
        };
        (recorder, writer)
    }

    /// From now on, how many of trial `id`'s steps are committed (steps 0
    /// to n − 1; the writer commits a trial's steps in order), until
    /// [`Recorder::untrack`].
    pub fn track(&self, id: &str) -> watch::Receiver<u32> {
        let (tx, rx) = watch::channel(0);
        lock(&self.durable).insert(id.to_owned(), tx);
        rx
    }

    /// Stops counting trial `id`'s committed steps (its receivers see the
    /// last count, then the channel close).
    pub fn untrack(&self, id: &str) {
        lock(&self.durable).remove(id);
    }

    /// Queues a record (waits while the queue is full).
    pub async fn send(&self, record: Record) {
        let started = std::time::Instant::now();
        if self.queue.send(record).await.is_err() {
            tracing::error!("the datastore writer has stopped; a record was not written");
        }
        // The step's hop to the datastore: the wait for room in the queue.
        metrics::histogram!("tandem_step_hop_seconds", "hop" => "datastore_queue")
            .record(started.elapsed().as_secs_f64());
        metrics::gauge!("tandem_datastore_queue_depth").set((QUEUE - self.queue.capacity()) as f64);
    }

    /// Writes a new trial's row with the next batch and waits for its
    /// commit (one writer, one connection: trial rows never wait on the
    /// database's write lock behind the steps).
    ///
    /// # Errors
    /// The datastore's refusal, or [`DatastoreError::Stopped`].
    pub async fn insert_trial(&self, row: TrialRow) -> Result<(), DatastoreError> {
        let (done, committed) = oneshot::channel();
        self.queue
            .send(Record::Trial(Box::new(row), done))
            .await
            .map_err(|_| DatastoreError::Stopped)?;
        committed.await.map_err(|_| DatastoreError::Stopped)?
    }

    /// Waits until everything queued before is committed: `true`, or
    /// `false` when some of it was not written (or the writer stopped).
    pub async fn flush(&self) -> bool {
        let (done, flushed) = oneshot::channel();
        if self.queue.send(Record::Flush(done)).await.is_err() {
            return false;
        }
        flushed.await.unwrap_or(false)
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

/// The writer: everything queued at once is one transaction (steps, then
/// the ends of trials), retried when the database fails. If the batch is
/// refused (a step of a trial whose records were deleted meanwhile, say), it
/// is written again trial by trial, so only that trial's records are lost.
async fn write(
    store: Datastore,
    mut rx: mpsc::Receiver<Record>,
    commits: watch::Sender<u64>,
    durable: Durable,
) {
    let mut batch = Vec::with_capacity(BATCH);
    while rx.recv_many(&mut batch, BATCH).await > 0 {
        let (mut trials, mut acks, mut flushes) = (Vec::new(), Vec::new(), Vec::new());
        let (mut steps, mut ends, mut close) = (Vec::new(), Vec::new(), false);
        for record in batch.drain(..) {
            match record {
                Record::Trial(row, ack) => {
                    trials.push(*row);
                    acks.push(ack);
                }
                Record::Step(step) => steps.push(*step),
                Record::End(end) => ends.push(end),
                Record::Flush(ack) => flushes.push(ack),
                Record::Close => close = true,
            }
        }
        let mut whole = true;
        metrics::gauge!("tandem_datastore_queue_depth").set(rx.len() as f64);
        if !trials.is_empty() || !steps.is_empty() || !ends.is_empty() {
            let started = std::time::Instant::now();
            let written = write_once(&store, &trials, &steps, &ends).await;
            metrics::histogram!("tandem_datastore_write_seconds")
                .record(started.elapsed().as_secs_f64());
            match written {
                Ok(()) => {
                    metrics::counter!("tandem_datastore_steps_written_total")
                        .increment(steps.len() as u64);
                    for ack in acks {
                        let _ = ack.send(Ok(()));
                    }
                    mark_durable(&durable, &steps);
                }
                Err(e @ DatastoreError::Fenced(_)) => {
                    tracing::error!(error = %e, trials = trials.len(), steps = steps.len(), ends = ends.len(), "records not written: this orchestrator's lease was taken over");
                    for ack in acks {
                        let _ = ack.send(Err(DatastoreError::Fenced(e.to_string())));
                    }
                    whole = false;
                }
                Err(e) => {
                    tracing::warn!(error = %e, "a batch of records was refused; writing it trial by trial");
                    write_each(&store, trials, acks, steps, ends, &durable).await;
                    whole = false;
                }
            }
        }
        for flush in flushes {
            let _ = flush.send(whole);
        }
        commits.send_modify(|n| *n += 1);
        if close {
            return;
        }
    }
}

/// Writes a refused batch again: each new trial alone (its starter learns
/// the answer), then each trial's steps and end, so only the trial at fault
/// loses its records.
async fn write_each(
    store: &Datastore,
    trials: Vec<TrialRow>,
    acks: Vec<oneshot::Sender<Result<(), DatastoreError>>>,
    steps: Vec<StepRow>,
    ends: Vec<TrialEnd>,
    durable: &Durable,
) {
    for (row, ack) in trials.into_iter().zip(acks) {
        let _ = ack.send(write_once(store, std::slice::from_ref(&row), &[], &[]).await);
    }
    let mut by_trial: BTreeMap<String, (Vec<StepRow>, Vec<TrialEnd>)> = BTreeMap::new();
    for s in steps {
        by_trial.entry(s.trial_id.clone()).or_default().0.push(s);
    }
    for e in ends {
        by_trial.entry(e.id.clone()).or_default().1.push(e);
    }
    for (trial, (steps, ends)) in by_trial {
        match write_once(store, &[], &steps, &ends).await {
            Ok(()) => mark_durable(durable, &steps),
            Err(e) => {
                tracing::error!(%trial, error = %e, steps = steps.len(), "the trial's records were not written");
            }
        }
    }
}

fn lock(durable: &Durable) -> std::sync::MutexGuard<'_, HashMap<String, watch::Sender<u32>>> {
    durable.lock().unwrap_or_else(|e| e.into_inner())
}

/// Raises the committed-step counts of the tracked trials among `steps`,
/// which were just committed.
fn mark_durable(durable: &Durable, steps: &[StepRow]) {
    let mut last: HashMap<&str, u32> = HashMap::new();
    for s in steps {
        let n = last.entry(&s.trial_id).or_default();
        *n = (*n).max(s.step + 1);
    }
    let tracked = lock(durable);
    for (id, n) in last {
        if let Some(count) = tracked.get(id) {
            count.send_if_modified(|c| {
                let raised = n > *c;
                *c = (*c).max(n);
                raised
            });
        }
    }
}

/// Writes one batch under one id, retried for up to [`OUTAGE`]: a retry that
/// finds the batch committed by an earlier attempt is done (and says so in
/// the log).
async fn write_once(
    store: &Datastore,
    trials: &[TrialRow],
    steps: &[StepRow],
    ends: &[TrialEnd],
) -> Result<(), DatastoreError> {
    let id = uuid::Uuid::now_v7().to_string();
    let written = retry(OUTAGE, || store.write_batch(&id, trials, steps, ends)).await?;
    if written == Written::Before {
        tracing::info!(
            batch = %id,
            steps = steps.len(),
            "the datastore had committed this batch before its answer was lost; it was not written again"
        );
    }
    Ok(())
}
