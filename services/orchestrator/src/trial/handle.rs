//! A trial as the service, its watchers and its client actor see it: its
//! progress, its steps while memory holds them, the human slot, and how it
//! is asked to stop. The trial's task ([`super::Runner`]) writes it.

use std::sync::Mutex;

use tandem_datastore::now_us;
use tandem_env::EpisodeMetrics;
use tandem_proto::v1;
use tandem_wire::{metrics_to_wire, timestamp_from_micros};
use tokio::sync::{mpsc, watch};

use crate::config::TrialConfig;

use super::events::ClientEvent;

/// Why a trial is asked to end before its episode does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    /// Ended by a caller or at shutdown (outcome TERMINATED).
    Terminate,
    /// This orchestrator lost its datastore lease: another one has taken the
    /// trial over and ended it as INTERRUPTED. Nothing more of it is
    /// written, and its client is told with ABORTED.
    LeaseLost,
}

/// What a trial's status says now.
#[derive(Debug, Clone, Default)]
struct Progress {
    state: v1::TrialState,
    outcome: v1::TrialOutcome,
    steps: u32,
    metrics: EpisodeMetrics,
    ended_us: Option<i64>,
    error: String,
    client: String,
}

/// A trial as the service, its watchers and its client actor see it.
#[derive(Debug)]
pub struct TrialHandle {
    /// Trial id.
    pub id: String,
    /// Its specification.
    pub config: TrialConfig,
    /// The layout played, flat sector-major.
    pub layout: Vec<u8>,
    /// When it was started (µs).
    pub created_us: i64,
    /// The model version resolved at the start (empty without one).
    pub agent_version: String,
    progress: Mutex<Progress>,
    /// Every step so far; `None` once a recorded trial's steps are
    /// committed after its end (the datastore serves them then).
    steps: Mutex<Option<Vec<v1::Step>>>,
    changed: watch::Sender<u64>,
    cancel: watch::Sender<Option<Stop>>,
    client_events: Option<mpsc::Sender<ClientEvent>>,
    slot: Mutex<Option<u64>>,
    /// A recorded trial's committed steps ([`tandem_datastore::Recorder::track`]).
    durable: Option<watch::Receiver<u32>>,
}

/// Why a client cannot take the human slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JoinRefused {
    /// The trial's human is not a client actor.
    NotAClientTrial,
    /// Another client holds the slot.
    Occupied,
    /// The trial has ended.
    Ended,
}

impl TrialHandle {
    /// A new trial's handle; `client_events` when its human is a client,
    /// `durable` when it records.
    pub fn new(
        id: String,
        config: TrialConfig,
        layout: Vec<u8>,
        agent_version: String,
        client_events: Option<mpsc::Sender<ClientEvent>>,
        durable: Option<watch::Receiver<u32>>,
    ) -> Self {
        let state = if client_events.is_some() {
            v1::TrialState::WaitingForHuman
        } else {
            v1::TrialState::Running
        };
        Self {
            id,
            config,
            layout,
            created_us: now_us(),
            agent_version,
            progress: Mutex::new(Progress {
                state,
                ..Progress::default()
            }),
            steps: Mutex::new(Some(Vec::new())),
            changed: watch::channel(0).0,
            cancel: watch::channel(None).0,
            client_events,
            slot: Mutex::new(None),
            durable,
        }
    }

    /// How many of a recorded trial's steps are committed, as that grows.
    pub fn durable(&self) -> Option<watch::Receiver<u32>> {
        self.durable.clone()
    }

    /// How many of a recorded trial's steps are committed now (0 for one
    /// that does not record).
    pub fn durable_steps(&self) -> u32 {
        self.durable.as_ref().map_or(0, |d| *d.borrow())
    }

    fn progress(&self) -> std::sync::MutexGuard<'_, Progress> {
        self.progress.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The wire form.
    pub fn to_proto(&self) -> v1::Trial {
        let p = self.progress().clone();
        v1::Trial {
            id: self.id.clone(),
            spec: Some(self.config.to_proto()),
            state: p.state as i32,
            outcome: p.outcome as i32,
            layout: Some(v1::Layout {
                trees: self.layout.iter().map(|&t| u32::from(t)).collect(),
            }),
            steps: p.steps,
            metrics: Some(metrics_to_wire(&p.metrics)),
            created: Some(timestamp_from_micros(self.created_us)),
            ended: p.ended_us.map(timestamp_from_micros),
            agent_version: self.agent_version.clone(),
            seed: self.config.seed,
            error: p.error,
            client: p.client,
        }
    }

    /// Whether the trial has ended.
    pub fn ended(&self) -> bool {
        self.progress().state == v1::TrialState::Ended
    }

    /// The trial's state.
    pub fn state(&self) -> v1::TrialState {
        self.progress().state
    }

    /// Why the trial is asked to stop, as that is decided (`None` until it
    /// is).
    pub(super) fn stop_requests(&self) -> watch::Receiver<Option<Stop>> {
        self.cancel.subscribe()
    }

    /// Asks the trial to end (outcome TERMINATED, if it has not ended).
    pub fn terminate(&self) {
        self.stop(Stop::Terminate);
    }

    /// Asks the trial to end for `why`; the first reason given stands.
    pub fn stop(&self, why: Stop) {
        self.cancel.send_if_modified(|stop| {
            let first = stop.is_none();
            if first {
                *stop = Some(why);
            }
            first
        });
    }

    /// Steps from `from` on, and whether the trial has ended (read together,
    /// so a watcher that sees `ended` has seen every step); `None` once the
    /// steps have left memory for the datastore ([`Self::forget_steps`]).
    pub fn steps_since(&self, from: usize) -> Option<(Vec<v1::Step>, bool)> {
        let steps = self.steps.lock().unwrap_or_else(|e| e.into_inner());
        let ended = self.ended();
        let steps = steps.as_ref()?;
        Some((steps.get(from..).unwrap_or_default().to_vec(), ended))
    }

    /// Drops the steps from memory: an ended trial whose steps and end the
    /// datastore has committed.
    pub fn forget_steps(&self) {
        *self.steps.lock().unwrap_or_else(|e| e.into_inner()) = None;
    }

    /// How many steps memory holds.
    pub fn steps_in_memory(&self) -> usize {
        let steps = self.steps.lock().unwrap_or_else(|e| e.into_inner());
        steps.as_ref().map_or(0, Vec::len)
    }

    /// Changes with every step and at the end.
    pub fn subscribe(&self) -> watch::Receiver<u64> {
        self.changed.subscribe()
    }

    /// Takes the human slot for `session`.
    ///
    /// # Errors
    /// Why it cannot.
    pub fn claim(&self, session: u64) -> Result<mpsc::Sender<ClientEvent>, JoinRefused> {
        let events = self
            .client_events
            .clone()
            .ok_or(JoinRefused::NotAClientTrial)?;
        if self.ended() {
            return Err(JoinRefused::Ended);
        }
        let mut slot = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        if slot.is_some() {
            return Err(JoinRefused::Occupied);
        }
        *slot = Some(session);
        Ok(events)
    }

    /// Frees the human slot if `session` holds it: the trial has no client
    /// until the next one joins (`Trial.client` says who is joined, not who
    /// was).
    pub fn release(&self, session: u64) {
        let mut slot = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        if *slot == Some(session) {
            *slot = None;
            drop(slot);
            self.progress().client.clear();
        }
    }

    /// A client joined as `name`: the trial runs.
    pub(super) fn set_client(&self, name: String) {
        let mut p = self.progress();
        p.client = name;
        if p.state == v1::TrialState::WaitingForHuman {
            p.state = v1::TrialState::Running;
        }
    }

    /// One more step, and the episode's metrics after it.
    pub(super) fn push(&self, step: v1::Step, metrics: EpisodeMetrics) {
        let mut guard = self.steps.lock().unwrap_or_else(|e| e.into_inner());
        let steps = guard.get_or_insert_default();
        steps.push(step);
        let mut p = self.progress();
        p.steps = steps.len() as u32;
        p.metrics = metrics;
        drop(p);
        drop(guard);
        self.changed.send_modify(|n| *n += 1);
    }

    /// The trial ended at `ended` (µs).
    pub(super) fn finish(&self, outcome: v1::TrialOutcome, error: String, ended: i64) {
        {
            let _steps = self.steps.lock().unwrap_or_else(|e| e.into_inner());
            let mut p = self.progress();
            p.state = v1::TrialState::Ended;
            p.outcome = outcome;
            p.ended_us = Some(ended);
            p.error = error;
            p.client.clear();
        }
        self.changed.send_modify(|n| *n += 1);
    }
}
