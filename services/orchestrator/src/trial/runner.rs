//! The task that runs a trial, tick by tick (see the module above).

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_datastore::{LEASE_LOST, Record, Recorder, StepRow, TrialEnd, now_us, step_to_wire};
use tandem_env::arm::Site;
use tandem_env::human::Human;
use tandem_env::{
    Action, AssistConfig, EpisodeMetrics, GridWorld, HumanAction, LoopGuard, Observation,
    OptionStep, Status, agreement_reward, assist_step, describe, human_action_index, manual_step,
    manual_tick_limit,
};
use tandem_models::fused::Tape;
use tandem_proto::names::name;
use tandem_proto::v1::{self, join_trial_response::Kind as Frame};
use tracing::Instrument;

use super::client::{ClientState, Wait};
use super::decide::Decision;
use super::{AgentSource, HumanSource, StandIn, Stop, TrialHandle};
use crate::peers::Peers;
use tandem_proto::wire::{human_to_wire, observation_to_wire};

/// One tick's inputs to [`Runner::execute`].
struct Tick<'a> {
    tick: u32,
    obs: &'a Observation,
    human: HumanAction,
    decision: Decision,
    surrogate: Option<Action>,
    assist: &'a AssistConfig,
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
    event: &'static str,
    terminated: bool,
    truncated: bool,
}

/// Everything a running trial needs besides its handle.
pub struct Runner {
    /// The trial.
    pub handle: Arc<TrialHandle>,
    /// The world, at its start.
    pub world: GridWorld,
    /// What a model agent remembers of the episode to stay out of loops.
    pub guard: LoopGuard,
    /// The machine on the trial's grid: each step's options and their time.
    pub site: Site,
    /// Peers.
    pub peers: Peers,
    /// The datastore writer, when the trial records (its trial row is
    /// written before the runner starts).
    pub recorder: Option<Recorder>,
    /// The human.
    pub human: HumanSource,
    /// The agent.
    pub agent: AgentSource,
    /// The agent's stand-in while it cannot be reached.
    pub stand_in: StandIn,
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
        // The steps before this one the encoder reads (its n_h − 1 last).
        let kept = match &self.agent {
            AgentSource::Model(m) => m.history.saturating_sub(1),
            _ => 0,
        };
        let mut past: VecDeque<v1::HistoryStep> = VecDeque::with_capacity(kept);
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
            manual_tick_limit(&config.grid)
        } else {
            config.grid.max_steps
        };
        let mut tick = 0u32;
        let mut degraded = false;
        // The state after a step is the next step's: computed once.
        let mut after: Option<Observation> = None;
        let (outcome, error) = loop {
            if let Some(stop) = *cancel.borrow() {
                break stopped(stop);
            }
            if self.world.is_done() || tick >= max_ticks {
                break (outcome_of(&self.world, metrics.success), String::new());
            }
            // Each step's work (and its log lines) under a span of its own.
            let step_span = tracing::debug_span!("step", trial = %handle.id, step = tick);
            let obs = after.take().unwrap_or_else(|| Observation::of(&self.world));
            let surrogate = if uses_surrogate {
                self.peers.surrogate(&self.world, &mut tape)
            } else {
                None
            };
            let current = v1::HistoryStep {
                state: Some(observation_to_wire(&obs)),
                human_action: 0,
                surrogate_action: human_to_wire(surrogate) as i32,
            };
            let started;
            let (human, decision) = match &mut self.human {
                HumanSource::None => {
                    started = Instant::now();
                    (
                        None,
                        self.decide(None, &past, &current)
                            .instrument(step_span.clone())
                            .await,
                    )
                }
                HumanSource::Simulated(h) => {
                    let a = h
                        .get_mut()
                        .unwrap_or_else(|e| e.into_inner())
                        .act(&self.world, &mut rng);
                    started = Instant::now();
                    (
                        a,
                        self.decide(a, &past, &current)
                            .instrument(step_span.clone())
                            .await,
                    )
                }
                HumanSource::Client(_) => {
                    let options = self
                        .decide_all(&past, &current)
                        .instrument(step_span.clone())
                        .await;
                    let options = match options {
                        Ok(o) => o,
                        Err(e) => break (v1::TrialOutcome::Terminated, e.to_string()),
                    };
                    let shown = options[0].clone();
                    let agent_responses = if matches!(self.agent, AgentSource::None) {
                        Vec::new()
                    } else {
                        options
                            .iter()
                            .map(|d| human_to_wire(d.agent) as i32)
                            .collect()
                    };
                    let frame = v1::ObservationFrame {
                        step: tick,
                        state: current.state.clone(),
                        trees: self.world.trees().iter().map(|&t| u32::from(t)).collect(),
                        agent_action: human_to_wire(shown.agent) as i32,
                        agent_responses,
                        z1: shown.z1,
                        durable_steps: handle.durable_steps(),
                    };
                    match self
                        .wait_for_client(tick, frame, &mut client, &mut cancel)
                        .await
                    {
                        Wait::Cancelled => {
                            break stopped((*cancel.borrow()).unwrap_or(Stop::Terminate));
                        }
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
            let row = step_span.in_scope(|| {
                self.execute(
                    Tick {
                        tick,
                        obs: &obs,
                        human,
                        decision,
                        surrogate,
                        assist: &client.assist,
                    },
                    &mut rng,
                    &mut metrics,
                )
            });
            after.clone_from(&row.after);
            if row.degraded != degraded {
                degraded = row.degraded;
                if degraded {
                    tracing::warn!(trial = %handle.id, step = tick, "degraded: a peer cannot be reached, the fallback stands in");
                } else {
                    tracing::info!(trial = %handle.id, step = tick, "recovered: every peer answers again");
                }
            }
            let step = step_to_wire(&row);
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
            let machine_time = row.options.as_ref().map_or(0.0, OptionStep::duration);
            if let Some(recorder) = &self.recorder {
                recorder.send(Record::Step(Box::new(row))).await;
            }
            // From the human's action (or the step's start) to the step
            // queued for the datastore; the real-time pause is not in it.
            metrics::histogram!("tandem_step_seconds").record(started.elapsed().as_secs_f64());
            // Real-time trials paced by machine time: the next observation
            // comes when the crane has done this step.
            let pause = machine_time * config.time_scale;
            if config.human_timeout().is_some() && pause > 0.0 && !self.world.is_done() {
                tokio::select! {
                    () = tokio::time::sleep(Duration::from_secs_f64(pause)) => {}
                    _ = cancel.changed() => {}
                }
            }
            tracing::trace!(trial = %handle.id, step = tick, micros = started.elapsed().as_micros() as u64, "step");
            if kept > 0 {
                if past.len() == kept {
                    past.pop_front();
                }
                past.push_back(v1::HistoryStep {
                    human_action: human_to_wire(human) as i32,
                    ..current
                });
            }
            tick += 1;
        };
        let ended_us = now_us();
        if !error.is_empty() {
            tracing::warn!(trial = %handle.id, %error, "trial ended by a failure");
        }
        tracing::info!(trial = %handle.id, steps = metrics.steps, success = metrics.success, outcome = ?outcome, "trial ended");
        metrics::counter!("tandem_trials_ended_total", "outcome" => outcome.as_str_name())
            .increment(1);
        // A recorded trial ends, for its watchers and its client, once its
        // steps and its end are committed. One whose lease was lost has its
        // end in the datastore already, written by the orchestrator that
        // took it over: nothing more of it is written.
        let lost = *cancel.borrow() == Some(Stop::LeaseLost);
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
                        outcome: name(outcome),
                        metrics,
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
        if let Some(frames) = &client.frames {
            let last = if lost {
                Err(tonic::Status::aborted(LEASE_LOST))
            } else {
                Ok(v1::JoinTrialResponse {
                    kind: Some(Frame::Ended(handle.to_proto())),
                })
            };
            let _ = frames.send(last).await;
        }
    }

    /// Steps the world and builds the step's record.
    fn execute(
        &mut self,
        tick: Tick<'_>,
        rng: &mut ChaCha8Rng,
        metrics: &mut EpisodeMetrics,
    ) -> StepRow {
        let Tick {
            tick,
            obs,
            human,
            decision,
            surrogate,
            assist,
        } = tick;
        let (from, payload) = ((obs.pos[0], obs.pos[1]), obs.payload);
        let mut options = None;
        let max_steps = self.handle.config.grid.max_steps;
        let done = match (decision.agent, decision.degraded) {
            (Some(agent), _) => {
                let s = assist_step(&mut self.world, assist, human, agent, rng)
                    .unwrap_or_else(|_| unreachable!("the loop stops when the episode ends"));
                self.guard.record(from, s.executed, s.grid.event);
                metrics.record(&s);
                options = Some(describe(
                    &self.site,
                    s.executed,
                    from,
                    payload,
                    &self.world,
                    &s.grid,
                ));
                Executed {
                    agent: Some(agent),
                    executed: Some(s.executed),
                    overridden: s.overridden,
                    r1: s.grid.reward,
                    r2: s.r2,
                    reward: s.reward,
                    event: s.grid.event.name(),
                    terminated: s.grid.terminated,
                    // Held steps count: the last tick may come before the
                    // world's own step limit.
                    truncated: s.grid.truncated || (!self.world.is_done() && tick + 1 >= max_steps),
                }
            }
            (None, true) => {
                // Degraded, holding position: nothing moves, the tick
                // counts (as `StepRow::metrics` counts it).
                metrics.steps += 1;
                metrics.ha_interactions += u32::from(human.is_some());
                Executed {
                    agent: None,
                    executed: None,
                    overridden: false,
                    r1: 0,
                    r2: 0.0,
                    reward: 0.0,
                    event: "idle",
                    terminated: false,
                    truncated: tick + 1 >= max_steps,
                }
            }
            (None, false) => {
                // Manual: the human's action is executed; the surrogate's
                // suggestion is recorded when asked for.
                let suggestion = surrogate.filter(|_| self.handle.config.record_suggestion);
                let s = manual_step(&mut self.world, human, tick)
                    .unwrap_or_else(|_| unreachable!("the loop stops when the episode ends"));
                let r1 = s.outcome.map_or(0, |o| o.reward);
                let r2 = suggestion.map_or(0.0, |a| agreement_reward(a, human));
                let reward = assist.c1 * f64::from(r1);
                metrics.record_manual(&s, suggestion, reward);
                // An idle tick moves nothing and is no option.
                if let (Some(action), Some(outcome)) = (human, &s.outcome) {
                    options = Some(describe(
                        &self.site,
                        action,
                        from,
                        payload,
                        &self.world,
                        outcome,
                    ));
                }
                Executed {
                    agent: suggestion,
                    executed: human,
                    overridden: false,
                    r1,
                    r2,
                    reward,
                    event: s.outcome.map_or("idle", |o| o.event.name()),
                    terminated: s.outcome.is_some_and(|o| o.terminated),
                    truncated: s.truncated,
                }
            }
        };
        metrics.machine_time_s += options.as_ref().map_or(0.0, OptionStep::duration);
        StepRow {
            trial_id: self.handle.id.clone(),
            step: tick,
            state: obs.clone(),
            trees: self.world.trees().to_vec(),
            after: Some(Observation::of(&self.world)),
            options,
            human_action: human_action_index(human),
            agent_action: done.agent.map(|a| a.index() as i8),
            executed_action: human_action_index(done.executed),
            overridden: done.overridden,
            z1: decision.z1,
            r1: done.r1,
            r2: done.r2,
            reward: done.reward,
            event: done.event.to_owned(),
            terminated: done.terminated,
            truncated: done.truncated,
            time_us: now_us(),
            degraded: decision.degraded,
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

fn outcome_of(world: &GridWorld, success: bool) -> v1::TrialOutcome {
    match world.status() {
        Status::Terminated if success => v1::TrialOutcome::Goal,
        Status::Terminated => v1::TrialOutcome::Trapped,
        _ => v1::TrialOutcome::Truncated,
    }
}
