//! The task that runs a trial, tick by tick (see the module above): each
//! tick the human proposes and the agent decides, the world executes, the
//! step is published (watchers, the client, the datastore), and real-time
//! trials pace the next observation by the machine's time.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_datastore::{LEASE_LOST, Record, Recorder, StepRow, TrialEnd, now_us, step_to_wire};
use tandem_env::arm::Site;
use tandem_env::human::Human;
use tandem_env::{
    Action, AssistConfig, EpisodeMetrics, GridWorld, HumanAction, Observation, OptionStep,
    StepOutcome, agreement_reward, assist_step, describe, human_action_index, manual_step,
    manual_tick_limit,
};
use tandem_models::fused::Tape;
use tandem_proto::v1::{self, join_trial_response::Kind as Frame};
use tandem_wire::{event_to_wire, human_to_wire, observation_to_wire};
use tokio::sync::{mpsc, watch};
use tracing::Instrument;

use super::client::{Answer, ClientLink};
use super::decide::{Decider, Decision, History, Moment};
use super::events::ClientEvent;
use super::handle::{Stop, TrialHandle};
use crate::peers::PeerError;
use crate::status::lease_lost;

/// Where `a_H` comes from.
pub enum HumanSource {
    /// An autonomous trial.
    None,
    /// A simulated human.
    Simulated(Box<dyn Human>),
    /// A client actor, through `JoinTrial`: the service's events for it.
    Client(mpsc::Receiver<ClientEvent>),
}

/// The human, as the runner asks it for a proposal.
enum Proposer {
    None,
    /// Behind a mutex only so the runner is `Sync`.
    Simulated(Mutex<Box<dyn Human>>),
    Client(ClientLink),
}

/// One tick's proposal and the decision on it.
struct Turn {
    /// The state the tick starts from.
    obs: Observation,
    /// That state with its surrogate label, for the encoder's window.
    current: v1::HistoryStep,
    human: HumanAction,
    decision: Decision,
    /// The surrogate's action (trials that use it).
    surrogate: Option<Action>,
    /// From the human's action (or the tick's start) on: the step's latency.
    started: Instant,
}

/// How a tick's proposal phase ended.
enum Proposal {
    Turn(Box<Turn>),
    Stopped(Stop),
    Failed(PeerError),
}

/// What a tick did, for its record.
struct Executed {
    /// The agent's action (manual trials: the surrogate's suggestion).
    agent: Option<Action>,
    executed: HumanAction,
    overridden: bool,
    r1: i32,
    r2: f64,
    reward: f64,
    event: v1::Event,
    terminated: bool,
    truncated: bool,
}

/// A running trial: its parts, and where its episode stands.
pub struct Runner {
    handle: Arc<TrialHandle>,
    world: GridWorld,
    /// The machine on the trial's grid: each step's options and their time.
    site: Site,
    /// The datastore writer, when the trial records (its trial row is
    /// written before the runner starts).
    recorder: Option<Recorder>,
    human: Proposer,
    decider: Decider,
    /// The autonomy settings in force (a client's operator may change them).
    assist: AssistConfig,
    rng: ChaCha8Rng,
    tape: Tape,
    metrics: EpisodeMetrics,
    history: History,
    /// Whether each tick asks the surrogate ([`Decider::uses_surrogate`]).
    uses_surrogate: bool,
    tick: u32,
    max_ticks: u32,
    /// Whether the last step was degraded (logged when that changes).
    degraded: bool,
    /// The state after a step is the next step's: computed once.
    after: Option<Observation>,
}

impl Runner {
    /// The runner of the trial `handle`, in `world`, its human from `human`
    /// and its agent `decider`; recording through `recorder` when given.
    pub fn new(
        handle: Arc<TrialHandle>,
        world: GridWorld,
        site: Site,
        recorder: Option<Recorder>,
        human: HumanSource,
        decider: Decider,
    ) -> Self {
        let config = &handle.config;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        rng.set_stream(1);
        // In a manual trial an idle human moves nothing and the tick counts:
        // the trial ends after 2 · max_steps ticks (as Stage II recordings).
        let max_ticks = if decider.manual() {
            manual_tick_limit(&config.grid)
        } else {
            config.grid.max_steps
        };
        let human = match human {
            HumanSource::None => Proposer::None,
            HumanSource::Simulated(h) => Proposer::Simulated(Mutex::new(h)),
            HumanSource::Client(events) => Proposer::Client(ClientLink::new(events)),
        };
        Self {
            assist: config.assist,
            uses_surrogate: decider.uses_surrogate(config.record_suggestion),
            history: decider.history(),
            max_ticks,
            rng,
            handle,
            world,
            site,
            recorder,
            human,
            decider,
            tape: Tape::default(),
            metrics: EpisodeMetrics::default(),
            tick: 0,
            degraded: false,
            after: None,
        }
    }

    /// Runs the trial to its end (goal, trapped, truncated, terminated, or a
    /// peer failure) and records it.
    pub async fn run(mut self) {
        let mut stop = self.handle.stop_requests();
        let (outcome, error) = loop {
            if let Some(why) = *stop.borrow() {
                break stopped(why);
            }
            if self.world.is_done() || self.tick >= self.max_ticks {
                break (outcome_of(&self.world, self.metrics.success), String::new());
            }
            // Each step's work (and its log lines) under a span of its own.
            let span = tracing::debug_span!("step", trial = %self.handle.id, step = self.tick);
            let turn = match self.propose(&mut stop).instrument(span.clone()).await {
                Proposal::Turn(turn) => turn,
                Proposal::Stopped(why) => break stopped(why),
                Proposal::Failed(e) => break (v1::TrialOutcome::Terminated, e.to_string()),
            };
            let row = span.in_scope(|| self.execute(&turn));
            let machine_time = self.publish(row, turn.started).await;
            self.pace(machine_time, &mut stop).await;
            tracing::trace!(trial = %self.handle.id, step = self.tick, micros = turn.started.elapsed().as_micros() as u64, "step");
            let Turn { current, human, .. } = *turn;
            self.history.remember(current, human);
            self.tick += 1;
        };
        let lost = *stop.borrow() == Some(Stop::LeaseLost);
        self.finish(outcome, error, lost).await;
    }

    /// The propose and decide phase: the human's proposal (a simulated
    /// human's, none, or a client's after it saw the observation) and the
    /// agent's decision on it.
    async fn propose(&mut self, stop: &mut watch::Receiver<Option<Stop>>) -> Proposal {
        let obs = self
            .after
            .take()
            .unwrap_or_else(|| Observation::of(&self.world));
        let surrogate = if self.uses_surrogate {
            self.decider.surrogate(&self.world, &mut self.tape)
        } else {
            None
        };
        let current = v1::HistoryStep {
            state: Some(observation_to_wire(&obs)),
            human_action: 0,
            surrogate_action: human_to_wire(surrogate) as i32,
        };
        let at = Moment {
            world: &self.world,
            history: &self.history,
            current: &current,
        };
        let decided = match &mut self.human {
            Proposer::None => {
                let started = Instant::now();
                self.decider
                    .decide(&at, None)
                    .await
                    .map(|d| (None, d, started))
            }
            Proposer::Simulated(h) => {
                let a = h
                    .get_mut()
                    .unwrap_or_else(|e| e.into_inner())
                    .act(&self.world, &mut self.rng);
                let started = Instant::now();
                self.decider.decide(&at, a).await.map(|d| (a, d, started))
            }
            Proposer::Client(link) => {
                let answer = link
                    .turn(
                        &self.decider,
                        &at,
                        self.tick,
                        &self.handle,
                        &mut self.assist,
                        stop,
                    )
                    .await;
                match answer {
                    Ok(Answer::Acted {
                        human,
                        decision,
                        started,
                    }) => Ok((human, decision, started)),
                    Ok(Answer::Stopped) => {
                        return Proposal::Stopped((*stop.borrow()).unwrap_or(Stop::Terminate));
                    }
                    Err(e) => Err(e),
                }
            }
        };
        match decided {
            Ok((human, decision, started)) => Proposal::Turn(Box::new(Turn {
                obs,
                current,
                human,
                decision,
                surrogate,
                started,
            })),
            Err(e) => Proposal::Failed(e),
        }
    }

    /// The execute phase: steps the world and builds the step's record.
    fn execute(&mut self, turn: &Turn) -> StepRow {
        let Turn {
            obs,
            human,
            decision,
            surrogate,
            ..
        } = turn;
        let (from, payload) = ((obs.pos[0], obs.pos[1]), obs.payload);
        let (done, outcome) = match (decision.agent, decision.degraded) {
            (Some(agent), _) => self.assisted(*human, agent, from),
            (None, true) => (self.held(*human), None),
            (None, false) => self.manual(*human, *surrogate),
        };
        // The step as options, timed by the crane (an idle tick is none).
        let options = outcome
            .map(|(action, grid)| describe(&self.site, action, from, payload, &self.world, &grid));
        self.metrics.machine_time_s += options.as_ref().map_or(0.0, OptionStep::duration);
        StepRow {
            trial_id: self.handle.id.clone(),
            step: self.tick,
            state: obs.clone(),
            trees: self.world.trees().to_vec(),
            after: Some(Observation::of(&self.world)),
            options,
            human_action: human_action_index(*human),
            agent_action: done.agent.map(|a| a.index() as i8),
            executed_action: human_action_index(done.executed),
            overridden: done.overridden,
            z1: decision.z1.clone(),
            r1: done.r1,
            r2: done.r2,
            reward: done.reward,
            event: done.event,
            terminated: done.terminated,
            truncated: done.truncated,
            time_us: now_us(),
            degraded: decision.degraded,
        }
    }

    /// A shared (or autonomous) step: the agent's action, the human's
    /// proposal beside it, by the `assist` rules. Returns what it did and
    /// the move it made.
    fn assisted(
        &mut self,
        human: HumanAction,
        agent: Action,
        from: (u16, u16),
    ) -> (Executed, Option<(Action, StepOutcome)>) {
        let s = assist_step(&mut self.world, &self.assist, human, agent, &mut self.rng)
            .unwrap_or_else(|_| unreachable!("the loop stops when the episode ends"));
        self.decider.record(from, s.executed, s.grid.event);
        self.metrics.record(&s);
        let max_steps = self.handle.config.grid.max_steps;
        let done = Executed {
            agent: Some(agent),
            executed: Some(s.executed),
            overridden: s.overridden,
            r1: s.grid.reward,
            r2: s.r2,
            reward: s.reward,
            event: event_to_wire(s.grid.event),
            terminated: s.grid.terminated,
            // Held steps count: the last tick may come before the world's
            // own step limit.
            truncated: s.grid.truncated || (!self.world.is_done() && self.tick + 1 >= max_steps),
        };
        (done, Some((s.executed, s.grid)))
    }

    /// A degraded step holding position: nothing moves, the tick counts
    /// (as `StepRow::metrics` counts it).
    fn held(&mut self, human: HumanAction) -> Executed {
        self.metrics.steps += 1;
        self.metrics.ha_interactions += u32::from(human.is_some());
        Executed {
            agent: None,
            executed: None,
            overridden: false,
            r1: 0,
            r2: 0.0,
            reward: 0.0,
            event: v1::Event::Idle,
            terminated: false,
            truncated: self.tick + 1 >= self.handle.config.grid.max_steps,
        }
    }

    /// A manual step: the human's action is executed; the surrogate's
    /// suggestion is recorded when the trial asks for it.
    fn manual(
        &mut self,
        human: HumanAction,
        surrogate: Option<Action>,
    ) -> (Executed, Option<(Action, StepOutcome)>) {
        let suggestion = surrogate.filter(|_| self.handle.config.record_suggestion);
        let s = manual_step(&mut self.world, human, self.tick)
            .unwrap_or_else(|_| unreachable!("the loop stops when the episode ends"));
        let r1 = s.outcome.map_or(0, |o| o.reward);
        let r2 = suggestion.map_or(0.0, |a| agreement_reward(a, human));
        let reward = self.assist.c1 * f64::from(r1);
        self.metrics.record_manual(&s, suggestion, reward);
        let done = Executed {
            agent: suggestion,
            executed: human,
            overridden: false,
            r1,
            r2,
            reward,
            event: s
                .outcome
                .map_or(v1::Event::Idle, |o| event_to_wire(o.event)),
            terminated: s.outcome.is_some_and(|o| o.terminated),
            truncated: s.truncated,
        };
        // An idle tick moves nothing and is no option.
        (done, human.zip(s.outcome))
    }

    /// The publish phase: the step to its watchers, its client and the
    /// datastore's queue. Returns the machine's time for the step (s).
    async fn publish(&mut self, row: StepRow, started: Instant) -> f64 {
        self.after.clone_from(&row.after);
        if row.degraded != self.degraded {
            self.degraded = row.degraded;
            let (trial, step) = (&self.handle.id, self.tick);
            if row.degraded {
                tracing::warn!(%trial, step, "degraded: a peer cannot be reached, the fallback stands in");
            } else {
                tracing::info!(%trial, step, "recovered: every peer answers again");
            }
        }
        let step = step_to_wire(&row);
        self.handle.push(step.clone(), self.metrics);
        if let Proposer::Client(link) = &mut self.human {
            link.send_step(step).await;
        }
        let machine_time = row.options.as_ref().map_or(0.0, OptionStep::duration);
        if let Some(recorder) = &self.recorder {
            recorder.send(Record::Step(Box::new(row))).await;
        }
        // From the human's action (or the step's start) to the step queued
        // for the datastore; the real-time pause is not in it.
        metrics::histogram!("tandem_step_seconds").record(started.elapsed().as_secs_f64());
        machine_time
    }

    /// The pace phase: a real-time trial paced by machine time shows the
    /// next observation once the crane has done this step.
    async fn pace(&self, machine_time: f64, stop: &mut watch::Receiver<Option<Stop>>) {
        let pause = machine_time * self.handle.config.time_scale;
        if self.handle.config.human_timeout().is_some() && pause > 0.0 && !self.world.is_done() {
            tokio::select! {
                () = tokio::time::sleep(Duration::from_secs_f64(pause)) => {}
                _ = stop.changed() => {}
            }
        }
    }

    /// Ends the trial: its end recorded (unless its lease was `lost`), its
    /// handle finished, its client told.
    async fn finish(self, outcome: v1::TrialOutcome, error: String, lost: bool) {
        let handle = &self.handle;
        let ended_us = now_us();
        if !error.is_empty() {
            tracing::warn!(trial = %handle.id, %error, "trial ended by a failure");
        }
        tracing::info!(trial = %handle.id, steps = self.metrics.steps, success = self.metrics.success, outcome = ?outcome, "trial ended");
        metrics::counter!("tandem_trials_ended_total", "outcome" => outcome.as_str_name())
            .increment(1);
        // A recorded trial ends, for its watchers and its client, once its
        // steps and its end are committed. One whose lease was lost has its
        // end in the datastore already, written by the orchestrator that
        // took it over: nothing more of it is written.
        let committed = match &self.recorder {
            Some(recorder) if lost => {
                recorder.untrack(&handle.id);
                false
            }
            Some(recorder) => {
                recorder
                    .send(Record::End(TrialEnd {
                        id: handle.id.clone(),
                        ended_us,
                        outcome,
                        metrics: self.metrics,
                        error: error.clone(),
                    }))
                    .await;
                let committed = recorder.flush().await;
                recorder.untrack(&handle.id);
                committed
            }
            None => false,
        };
        handle.finish(outcome, error, ended_us);
        // The datastore serves a committed trial's steps: memory keeps none.
        if committed {
            handle.forget_steps();
        }
        if let Proposer::Client(link) = &self.human {
            link.end(if lost {
                Err(lease_lost())
            } else {
                Ok(v1::JoinTrialResponse {
                    kind: Some(Frame::Ended(handle.to_proto())),
                })
            })
            .await;
        }
    }
}

/// The outcome and error of a trial asked to stop.
fn stopped(why: Stop) -> (v1::TrialOutcome, String) {
    match why {
        Stop::Terminate => (v1::TrialOutcome::Terminated, String::new()),
        Stop::LeaseLost => (v1::TrialOutcome::Interrupted, LEASE_LOST.to_owned()),
    }
}

/// How an episode that ended in `world` came out (`success`: at the goal).
fn outcome_of(world: &GridWorld, success: bool) -> v1::TrialOutcome {
    use tandem_env::Status as Episode;
    match world.status() {
        Episode::Terminated if success => v1::TrialOutcome::Goal,
        Episode::Terminated => v1::TrialOutcome::Trapped,
        _ => v1::TrialOutcome::Truncated,
    }
}
