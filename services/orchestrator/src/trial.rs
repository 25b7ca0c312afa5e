//! One trial: its shared state (read by the service, watchers and the client
//! actor) and the task that runs it, step by step.
//!
//! Each step: the human's proposal (a simulated human's, or the client
//! actor's, or none after the human timeout), `z1` from the encoder over the
//! last two steps, `a_A` from the agent, the `assist` step, then the step is
//! kept for watchers, sent to the client and queued for the datastore.
//!
//! A client actor is a person: the trial computes `z1` and `a_A` for all
//! five possible proposals *before* it shows the observation (the policy is
//! greedy, so the answer is the same as asking afterwards), and the step
//! happens the moment the action arrives, with no service hop on the path.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use futures_util::future::try_join_all;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_env::human::Human;
use tandem_env::{
    Action, AssistConfig, EpisodeMetrics, GridWorld, HumanAction, Observation, Solution, Status,
    agreement_reward, assist_feature_len, assist_step, human_action_index, write_assist_features,
    write_features,
};
use tandem_models::fused::Tape;
use tandem_proto::v1::{self, join_trial_response::Kind as Frame};
use tokio::sync::{mpsc, watch};
use tonic::Code;

use crate::config::{TrialConfig, assist_from_proto, assist_to_proto};
use crate::convert::{
    human_from_wire, human_to_proto, metrics_to_proto, now_us, observation_to_proto, step_to_proto,
    timestamp,
};
use crate::datastore::{StepRow, TrialEnd};
use crate::peers::{Peers, ResolvedModel};
use crate::recorder::{Record, Recorder};

/// Frames to a joined client actor.
pub type FrameSender = mpsc::Sender<Result<v1::JoinTrialResponse, tonic::Status>>;

/// What the client side of `JoinTrial` tells the trial task.
#[derive(Debug)]
pub enum ClientEvent {
    /// A client took the human slot.
    Joined {
        /// Its session.
        session: u64,
        /// The name it joined as.
        name: String,
        /// Where its frames go.
        frames: FrameSender,
    },
    /// The client's stream ended.
    Left {
        /// Its session.
        session: u64,
    },
    /// An action frame.
    Action {
        /// The sending session.
        session: u64,
        /// The frame.
        frame: v1::HumanActionFrame,
    },
    /// New autonomy settings (trials with `operator_assist`).
    Assist {
        /// The sending session.
        session: u64,
        /// The settings asked for.
        settings: v1::AssistSettings,
    },
}

/// Where `a_H` comes from.
pub enum HumanSource {
    /// An autonomous trial.
    None,
    /// A simulated human (behind a mutex only so the runner is `Sync`).
    Simulated(Mutex<Box<dyn Human>>),
    /// A client actor, through `JoinTrial`.
    Client(mpsc::Receiver<ClientEvent>),
}

/// Where `a_A` comes from.
#[derive(Debug)]
pub enum AgentSource {
    /// A manual trial.
    None,
    /// The agent service.
    Model(ResolvedModel),
    /// The exact planner, solved at the start.
    Planner(Box<Solution>),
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
    steps: Mutex<Vec<v1::Step>>,
    changed: watch::Sender<u64>,
    cancel: watch::Sender<bool>,
    client_events: Option<mpsc::Sender<ClientEvent>>,
    slot: Mutex<Option<u64>>,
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
    /// A new trial's handle; `client_events` when its human is a client.
    pub fn new(
        id: String,
        config: TrialConfig,
        layout: Vec<u8>,
        agent_version: String,
        client_events: Option<mpsc::Sender<ClientEvent>>,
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
            steps: Mutex::new(Vec::new()),
            changed: watch::channel(0).0,
            cancel: watch::channel(false).0,
            client_events,
            slot: Mutex::new(None),
        }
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
            metrics: Some(metrics_to_proto(&p.metrics)),
            created: Some(timestamp(self.created_us)),
            ended: p.ended_us.map(timestamp),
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

    /// Asks the trial to end (outcome TERMINATED, if it has not ended).
    pub fn terminate(&self) {
        self.cancel.send_replace(true);
    }

    /// Steps from `from` on, and whether the trial has ended (read together,
    /// so a watcher that sees `ended` has seen every step).
    pub fn steps_since(&self, from: usize) -> (Vec<v1::Step>, bool) {
        let steps = self.steps.lock().unwrap_or_else(|e| e.into_inner());
        let ended = self.ended();
        (steps.get(from..).unwrap_or_default().to_vec(), ended)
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

    /// Frees the human slot if `session` holds it.
    pub fn release(&self, session: u64) {
        let mut slot = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        if *slot == Some(session) {
            *slot = None;
        }
    }

    fn set_client(&self, name: String) {
        let mut p = self.progress();
        p.client = name;
        if p.state == v1::TrialState::WaitingForHuman {
            p.state = v1::TrialState::Running;
        }
    }

    fn push(&self, step: v1::Step, metrics: EpisodeMetrics) {
        let mut steps = self.steps.lock().unwrap_or_else(|e| e.into_inner());
        steps.push(step);
        let mut p = self.progress();
        p.steps = steps.len() as u32;
        p.metrics = metrics;
        drop(p);
        drop(steps);
        self.changed.send_modify(|n| *n += 1);
    }

    fn finish(&self, outcome: v1::TrialOutcome, error: String) -> i64 {
        let ended = now_us();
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
        ended
    }

    /// Drops the in-memory steps of an ended trial (they are in the
    /// datastore if it was recorded).
    pub fn forget_steps(&self) {
        self.steps.lock().unwrap_or_else(|e| e.into_inner()).clear();
    }
}

/// What a candidate proposal leads to.
#[derive(Debug, Clone)]
struct Decision {
    agent: Option<Action>,
    z1: Vec<f32>,
}

/// Everything a running trial needs besides its handle.
pub struct Runner {
    /// The trial.
    pub handle: Arc<TrialHandle>,
    /// The world, at its start.
    pub world: GridWorld,
    /// Peers.
    pub peers: Peers,
    /// The datastore writer, when the trial records (its trial row is
    /// written before the runner starts).
    pub recorder: Option<Recorder>,
    /// The human.
    pub human: HumanSource,
    /// The agent.
    pub agent: AgentSource,
}

/// The client actor's state inside the task.
struct ClientState {
    session: Option<u64>,
    frames: Option<FrameSender>,
    joined_once: bool,
    /// The autonomy settings in force (the operator may change them).
    assist: AssistConfig,
}

enum Wait {
    Action(HumanAction),
    Cancelled,
}

impl Runner {
    /// Runs the trial to its end (goal, trapped, truncated, terminated, or a
    /// peer failure) and records it.
    pub async fn run(mut self) {
        let handle = Arc::clone(&self.handle);
        let config = handle.config.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        rng.set_stream(1);
        let mut cancel = handle.cancel.subscribe();
        let mut tape = Tape::default();
        let mut metrics = EpisodeMetrics::default();
        let mut previous: Option<v1::HistoryStep> = None;
        let mut client = ClientState {
            session: None,
            frames: None,
            joined_once: false,
            assist: config.assist,
        };
        let manual = matches!(self.agent, AgentSource::None);
        // The surrogate labels the encoder's history (shared policies) and is
        // the suggestion a manual trial records; other trials skip it.
        let uses_surrogate = match &self.agent {
            AgentSource::Model(m) => m.shared,
            AgentSource::None => config.record_suggestion,
            AgentSource::Planner(_) => false,
        };
        // In a manual trial an idle human moves nothing and the tick counts:
        // the trial ends after 2 · max_steps ticks (as Stage II recordings).
        let max_ticks = if manual {
            2 * config.grid.max_steps
        } else {
            config.grid.max_steps
        };
        let mut tick = 0u32;
        let (outcome, error) = loop {
            if *cancel.borrow() {
                break (v1::TrialOutcome::Terminated, String::new());
            }
            if self.world.is_done() || tick >= max_ticks {
                break (outcome_of(&self.world, metrics.success), String::new());
            }
            let obs = Observation::of(&self.world);
            let surrogate = if uses_surrogate {
                self.peers.surrogate(&self.world, &mut tape)
            } else {
                None
            };
            let current = v1::HistoryStep {
                state: Some(observation_to_proto(&obs)),
                human_action: 0,
                surrogate_action: human_to_proto(surrogate) as i32,
            };
            let started;
            let (human, decision) = match &mut self.human {
                HumanSource::None => {
                    started = Instant::now();
                    (None, self.decide(None, &previous, &current).await)
                }
                HumanSource::Simulated(h) => {
                    let a = h
                        .get_mut()
                        .unwrap_or_else(|e| e.into_inner())
                        .act(&self.world, &mut rng);
                    started = Instant::now();
                    (a, self.decide(a, &previous, &current).await)
                }
                HumanSource::Client(_) => {
                    let options = self.decide_all(&previous, &current).await;
                    let options = match options {
                        Ok(o) => o,
                        Err(e) => break (v1::TrialOutcome::Terminated, e.to_string()),
                    };
                    let shown = options[0].clone();
                    let frame = v1::ObservationFrame {
                        step: tick,
                        state: current.state.clone(),
                        trees: self.world.trees().iter().map(|&t| u32::from(t)).collect(),
                        agent_action: human_to_proto(shown.agent) as i32,
                        z1: shown.z1,
                    };
                    match self
                        .wait_for_client(tick, frame, &mut client, &mut cancel)
                        .await
                    {
                        Wait::Cancelled => break (v1::TrialOutcome::Terminated, String::new()),
                        Wait::Action(a) => {
                            started = Instant::now();
                            let i = a.map_or(0, |a| a.index() + 1);
                            (a, Ok(options[i].clone()))
                        }
                    }
                }
            };
            let decision = match decision {
                Ok(d) => d,
                Err(e) => break (v1::TrialOutcome::Terminated, e.to_string()),
            };
            let row = self.execute(
                tick,
                &obs,
                human,
                decision,
                surrogate,
                &client.assist,
                &mut rng,
                &mut metrics,
            );
            let step = step_to_proto(&row);
            handle.push(step.clone(), metrics);
            if let Some(frames) = &client.frames
                && frames
                    .send(Ok(v1::JoinTrialResponse {
                        kind: Some(Frame::Step(step)),
                    }))
                    .await
                    .is_err()
            {
                client.frames = None;
            }
            if let Some(recorder) = &self.recorder {
                recorder.send(Record::Step(Box::new(row))).await;
            }
            tracing::trace!(trial = %handle.id, step = tick, micros = started.elapsed().as_micros() as u64, "step");
            previous = Some(v1::HistoryStep {
                human_action: human_to_proto(human) as i32,
                ..current
            });
            tick += 1;
        };
        let ended_us = handle.finish(outcome, error.clone());
        if !error.is_empty() {
            tracing::warn!(trial = %handle.id, %error, "trial ended by a failure");
        }
        tracing::info!(trial = %handle.id, steps = metrics.steps, success = metrics.success, outcome = ?outcome, "trial ended");
        if let Some(frames) = &client.frames {
            let _ = frames
                .send(Ok(v1::JoinTrialResponse {
                    kind: Some(Frame::Ended(handle.to_proto())),
                }))
                .await;
        }
        if let Some(recorder) = &self.recorder {
            recorder
                .send(Record::End(TrialEnd {
                    id: handle.id.clone(),
                    ended_us,
                    outcome: outcome_name(outcome).to_owned(),
                    metrics,
                }))
                .await;
        }
    }

    /// Steps the world and builds the step's record.
    #[allow(clippy::too_many_arguments)]
    fn execute(
        &mut self,
        tick: u32,
        obs: &Observation,
        human: HumanAction,
        decision: Decision,
        surrogate: Option<Action>,
        assist: &AssistConfig,
        rng: &mut ChaCha8Rng,
        metrics: &mut EpisodeMetrics,
    ) -> StepRow {
        let (agent, executed, overridden, r1, r2, reward, event, terminated, truncated) =
            match decision.agent {
                Some(agent) => {
                    let s = assist_step(&mut self.world, assist, human, agent, rng)
                        .unwrap_or_else(|_| unreachable!("the loop stops when the episode ends"));
                    metrics.record(&s);
                    (
                        Some(agent),
                        Some(s.executed),
                        s.overridden,
                        s.grid.reward,
                        s.r2,
                        s.reward,
                        s.grid.event.name(),
                        s.grid.terminated,
                        s.grid.truncated,
                    )
                }
                None => {
                    // Manual: the human's action is executed; the surrogate's
                    // suggestion is recorded when asked for.
                    let suggestion = surrogate.filter(|_| self.handle.config.record_suggestion);
                    let outcome = human.map(|a| {
                        self.world.step(a).unwrap_or_else(|_| {
                            unreachable!("the loop stops when the episode ends")
                        })
                    });
                    let r1 = outcome.map_or(0, |o| o.reward);
                    let r2 = suggestion.map_or(0.0, |s| agreement_reward(s, human));
                    let reward = assist.c1 * f64::from(r1);
                    metrics.steps += 1;
                    if let Some(h) = human {
                        metrics.ha_interactions += 1;
                        metrics.aa_followed += u32::from(suggestion == Some(h));
                    }
                    metrics.return_ += reward;
                    metrics.success |= outcome.is_some_and(|o| o.success());
                    let truncated = outcome.is_some_and(|o| o.truncated)
                        || (!self.world.is_done() && tick + 1 >= 2 * self.world.config().max_steps);
                    (
                        suggestion,
                        human,
                        false,
                        r1,
                        r2,
                        reward,
                        outcome.map_or("idle", |o| o.event.name()),
                        outcome.is_some_and(|o| o.terminated),
                        truncated,
                    )
                }
            };
        StepRow {
            trial_id: self.handle.id.clone(),
            step: tick,
            state: obs.clone(),
            trees: self.world.trees().to_vec(),
            human_action: human_action_index(human),
            agent_action: agent.map(|a| a.index() as i8),
            executed_action: human_action_index(executed),
            overridden,
            z1: decision.z1,
            r1,
            r2,
            reward,
            event: event.to_owned(),
            terminated,
            truncated,
            time_us: now_us(),
        }
    }

    /// `z1` and `a_A` for one proposal.
    async fn decide(
        &self,
        human: HumanAction,
        previous: &Option<v1::HistoryStep>,
        current: &v1::HistoryStep,
    ) -> Result<Decision, tonic::Status> {
        match &self.agent {
            AgentSource::None => Ok(Decision {
                agent: None,
                z1: Vec::new(),
            }),
            AgentSource::Planner(solution) => Ok(Decision {
                agent: solution.best_action(&self.world),
                z1: Vec::new(),
            }),
            AgentSource::Model(model) if !model.shared => {
                let mut features = vec![0.0; self.world.config().feature_len()];
                write_features(&self.world, &mut features);
                Ok(Decision {
                    agent: Some(self.peers.decide(features, &model.pin).await?),
                    z1: Vec::new(),
                })
            }
            AgentSource::Model(model) => {
                let mut history = Vec::with_capacity(2);
                history.extend(previous.iter().cloned());
                history.push(v1::HistoryStep {
                    human_action: human_to_proto(human) as i32,
                    ..current.clone()
                });
                let z1 = self.peers.encode(history).await?;
                let mut features = vec![0.0; assist_feature_len(&self.world)];
                write_assist_features(&self.world, &z1, human, &mut features);
                Ok(Decision {
                    agent: Some(self.peers.decide(features, &model.pin).await?),
                    z1: z1.to_vec(),
                })
            }
        }
    }

    /// Decisions for each possible proposal, indexed by `a_H + 1`.
    async fn decide_all(
        &self,
        previous: &Option<v1::HistoryStep>,
        current: &v1::HistoryStep,
    ) -> Result<Vec<Decision>, tonic::Status> {
        let candidates: Vec<HumanAction> =
            std::iter::once(None).chain(Action::ALL.map(Some)).collect();
        if matches!(&self.agent, AgentSource::Model(m) if m.shared) {
            try_join_all(
                candidates
                    .into_iter()
                    .map(|h| self.decide(h, previous, current)),
            )
            .await
        } else {
            // The action does not depend on the proposal.
            let d = self.decide(None, previous, current).await?;
            Ok(vec![d; 5])
        }
    }

    /// Shows `frame` to the client and waits for its action, the human
    /// timeout, or the end. Joins, leaves and bad frames are handled here.
    async fn wait_for_client(
        &mut self,
        tick: u32,
        frame: v1::ObservationFrame,
        client: &mut ClientState,
        cancel: &mut watch::Receiver<bool>,
    ) -> Wait {
        let HumanSource::Client(events) = &mut self.human else {
            unreachable!("only client trials wait for a client")
        };
        let show = |frames: &FrameSender| {
            let _ = frames.try_send(Ok(v1::JoinTrialResponse {
                kind: Some(Frame::Observation(frame.clone())),
            }));
        };
        if let Some(frames) = &client.frames {
            show(frames);
        }
        let timeout = self.handle.config.human_timeout();
        // Before anyone joined, the trial waits (state WAITING_FOR_HUMAN);
        // the clock starts when someone is there to act.
        let mut deadline = timeout
            .filter(|_| client.joined_once)
            .map(|t| tokio::time::Instant::now() + t);
        loop {
            let timer = async {
                match deadline {
                    Some(d) => tokio::time::sleep_until(d).await,
                    None => std::future::pending().await,
                }
            };
            tokio::select! {
                _ = cancel.changed() => return Wait::Cancelled,
                () = timer => return Wait::Action(None),
                event = events.recv() => match event {
                    None => return Wait::Cancelled,
                    Some(ClientEvent::Joined { session, name, frames }) => {
                        show(&frames);
                        client.session = Some(session);
                        client.frames = Some(frames);
                        client.joined_once = true;
                        if deadline.is_none() {
                            deadline = timeout.map(|t| tokio::time::Instant::now() + t);
                        }
                        self.handle.set_client(if name.is_empty() { format!("session-{session}") } else { name });
                    }
                    Some(ClientEvent::Left { session }) => {
                        if client.session == Some(session) {
                            client.session = None;
                            client.frames = None;
                        }
                    }
                    Some(ClientEvent::Action { session, frame: f }) => {
                        if client.session != Some(session) {
                            continue;
                        }
                        let error = |code: Code, message: String| v1::JoinTrialResponse {
                            kind: Some(Frame::Error(v1::ErrorFrame { code: code as i32, message })),
                        };
                        let reply = if f.step != tick {
                            error(
                                Code::FailedPrecondition,
                                format!("action for step {}, but the trial is at step {tick}", f.step),
                            )
                        } else if let Some(a) = human_from_wire(f.action) {
                            return Wait::Action(a);
                        } else {
                            error(
                                Code::InvalidArgument,
                                format!("action {} is out of range (0 none, 1 left, 2 right, 3 front, 4 back)", f.action),
                            )
                        };
                        if let Some(frames) = &client.frames {
                            let _ = frames.try_send(Ok(reply));
                        }
                    }
                    Some(ClientEvent::Assist { session, settings }) => {
                        if client.session != Some(session) {
                            continue;
                        }
                        let reply = if self.handle.config.operator_assist {
                            match assist_from_proto(&settings) {
                                Ok(mut assist) => {
                                    // The R1 scale is the trial's unless the operator names one.
                                    if settings.r1_scale == v1::R1Scale::Unspecified as i32 {
                                        assist.r1_scale = client.assist.r1_scale;
                                    }
                                    tracing::info!(trial = %self.handle.id, c1 = assist.c1, c2 = assist.c2, "operator changed the autonomy settings");
                                    let frame = Frame::Assist(assist_to_proto(&assist));
                                    client.assist = assist;
                                    frame
                                }
                                Err(status) => Frame::Error(v1::ErrorFrame { code: status.code() as i32, message: status.message().to_owned() }),
                            }
                        } else {
                            Frame::Error(v1::ErrorFrame {
                                code: Code::FailedPrecondition as i32,
                                message: format!("trial {} does not let its operator change the autonomy settings", self.handle.id),
                            })
                        };
                        if let Some(frames) = &client.frames {
                            let _ = frames.try_send(Ok(v1::JoinTrialResponse { kind: Some(reply) }));
                        }
                    }
                }
            }
        }
    }
}

fn outcome_of(world: &GridWorld, success: bool) -> v1::TrialOutcome {
    match world.status() {
        Status::Terminated if success => v1::TrialOutcome::Goal,
        Status::Terminated => v1::TrialOutcome::Trapped,
        _ => v1::TrialOutcome::Truncated,
    }
}

/// The datastore's outcome name.
pub fn outcome_name(o: v1::TrialOutcome) -> &'static str {
    match o {
        v1::TrialOutcome::Goal => "goal",
        v1::TrialOutcome::Trapped => "trapped",
        v1::TrialOutcome::Truncated => "truncated",
        v1::TrialOutcome::Terminated => "terminated",
        v1::TrialOutcome::Unspecified => "",
    }
}
