//! What the agent does at a step: `z1` from the encoder, `a_A` from the
//! agent (or the planner), the stand-in's action when a peer cannot be
//! reached, and, for a client actor, the decision for each possible key.

use std::collections::VecDeque;

use futures_util::future::try_join_all;
use tandem_env::{
    Action, Event, GridWorld, HumanAction, LoopGuard, Solution, Z1_LEN, assist_feature_len,
    write_assist_features, write_features,
};
use tandem_models::fused::Tape;
use tandem_proto::v1;
use tandem_wire::human_to_wire;
use tandem_wire::trial::PLANNER;

use crate::peers::{PeerError, Peers, ResolvedModel};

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

/// What stands in for the agent at a degraded step: the trial's
/// [`crate::config::Fallback`], its planner solved at the start.
#[derive(Debug)]
pub enum StandIn {
    /// The human's proposal; hold position without one.
    Human,
    /// Hold position.
    Hold,
    /// The exact planner.
    Planner(Box<Solution>),
}

impl StandIn {
    /// The stand-in's action for the human's proposal `human` in `world`
    /// (`None`: hold position).
    pub fn action(&self, world: &GridWorld, human: HumanAction) -> Option<Action> {
        match self {
            StandIn::Human => human,
            StandIn::Hold => None,
            StandIn::Planner(solution) => solution.best_action(world),
        }
    }
}

/// What a candidate proposal leads to.
#[derive(Debug, Clone)]
pub(super) struct Decision {
    /// `a_A` (at a degraded step the stand-in's; `None` there: hold).
    pub(super) agent: Option<Action>,
    pub(super) z1: Vec<f32>,
    /// A peer could not be reached: the stand-in decided, or the agent saw
    /// `z1 = 0`.
    pub(super) degraded: bool,
}

/// The steps before this one that the encoder reads (its `n_h − 1` last).
#[derive(Debug)]
pub(super) struct History {
    kept: usize,
    past: VecDeque<v1::HistoryStep>,
}

impl History {
    /// Keeps `step` (the state and surrogate label of a step just played)
    /// with the human's proposal there, dropping the oldest beyond the
    /// window.
    pub(super) fn remember(&mut self, step: v1::HistoryStep, human: HumanAction) {
        if self.kept == 0 {
            return;
        }
        if self.past.len() == self.kept {
            self.past.pop_front();
        }
        self.past.push_back(v1::HistoryStep {
            human_action: human_to_wire(human) as i32,
            ..step
        });
    }

    /// The encoder's window for a step: the past steps, then `current`
    /// with proposal `human`.
    fn window(&self, current: &v1::HistoryStep, human: HumanAction) -> Vec<v1::HistoryStep> {
        let mut window = Vec::with_capacity(self.past.len() + 1);
        window.extend(self.past.iter().cloned());
        window.push(v1::HistoryStep {
            human_action: human_to_wire(human) as i32,
            ..current.clone()
        });
        window
    }
}

/// What a step is decided on: the world before it, the encoder's past
/// steps, and this step's state with its surrogate label.
pub(super) struct Moment<'a> {
    pub(super) world: &'a GridWorld,
    pub(super) history: &'a History,
    pub(super) current: &'a v1::HistoryStep,
}

/// The trial's agent: its source, its stand-in, the loop guard a model
/// agent's preferences go through, and the peers it asks.
#[derive(Debug)]
pub struct Decider {
    agent: AgentSource,
    stand_in: StandIn,
    guard: LoopGuard,
    peers: Peers,
}

impl Decider {
    /// An agent from `agent`, `stand_in` standing in while a peer cannot be
    /// reached.
    pub fn new(agent: AgentSource, stand_in: StandIn, guard: LoopGuard, peers: Peers) -> Self {
        Self {
            agent,
            stand_in,
            guard,
            peers,
        }
    }

    /// The agent as the trial records it: the model version resolved at
    /// the start, `planner`, or empty without an agent.
    pub fn version(&self) -> String {
        match &self.agent {
            AgentSource::Model(m) => m.version.clone(),
            AgentSource::Planner(_) => PLANNER.to_owned(),
            AgentSource::None => String::new(),
        }
    }

    /// Whether the trial has no agent (a manual trial).
    pub(super) fn manual(&self) -> bool {
        matches!(self.agent, AgentSource::None)
    }

    /// Whether each step needs the surrogate's action: it labels the
    /// encoder's history (shared policies) and is the suggestion a manual
    /// trial records when `record_suggestion`.
    pub(super) fn uses_surrogate(&self, record_suggestion: bool) -> bool {
        match &self.agent {
            AgentSource::Model(m) => m.shared,
            AgentSource::None => record_suggestion,
            AgentSource::Planner(_) => false,
        }
    }

    /// An empty encoder window of the policy's length.
    pub(super) fn history(&self) -> History {
        let kept = match &self.agent {
            AgentSource::Model(m) => m.history.saturating_sub(1),
            _ => 0,
        };
        History {
            kept,
            past: VecDeque::with_capacity(kept),
        }
    }

    /// The surrogate optimum's action in `world`.
    pub(super) fn surrogate(&self, world: &GridWorld, tape: &mut Tape) -> Option<Action> {
        self.peers.surrogate(world, tape)
    }

    /// Tells the loop guard what was executed from `from`.
    pub(super) fn record(&mut self, from: (u16, u16), executed: Action, event: Event) {
        self.guard.record(from, executed, event);
    }

    /// `z1` and `a_A` for one proposal.
    pub(super) async fn decide(
        &self,
        at: &Moment<'_>,
        human: HumanAction,
    ) -> Result<Decision, PeerError> {
        match &self.agent {
            AgentSource::None => Ok(Decision {
                agent: None,
                z1: Vec::new(),
                degraded: false,
            }),
            AgentSource::Planner(solution) => Ok(Decision {
                agent: solution.best_action(at.world),
                z1: Vec::new(),
                degraded: false,
            }),
            AgentSource::Model(model) if !model.shared => {
                let mut features = vec![0.0; at.world.config().feature_len()];
                write_features(at.world, &mut features);
                self.ask_agent(at.world, features, &model.pin, human, Vec::new(), false)
                    .await
            }
            AgentSource::Model(model) => {
                let window = at.history.window(at.current, human);
                // Without the encoder the agent still decides, on z1 = 0.
                let (z1, lost_encoder) = match self.peers.encode(window).await {
                    Ok(z1) => (z1, false),
                    Err(e) if e.unreachable() => ([0.0; Z1_LEN], true),
                    Err(e) => return Err(e),
                };
                let mut features = vec![0.0; assist_feature_len(at.world)];
                write_assist_features(at.world, &z1, human, &mut features);
                self.ask_agent(
                    at.world,
                    features,
                    &model.pin,
                    human,
                    z1.to_vec(),
                    lost_encoder,
                )
                .await
            }
        }
    }

    /// The agent's decision on `features`, or the stand-in's for `human`
    /// when the agent cannot be reached.
    async fn ask_agent(
        &self,
        world: &GridWorld,
        features: Vec<f32>,
        pin: &str,
        human: HumanAction,
        z1: Vec<f32>,
        degraded: bool,
    ) -> Result<Decision, PeerError> {
        match self.peers.decide(features, pin).await {
            Ok(preference) => Ok(Decision {
                agent: Some(self.guard.choose(world.position(), &preference)),
                z1,
                degraded,
            }),
            Err(e) if e.unreachable() => Ok(self.stand_in(world, human, z1)),
            Err(e) => Err(e),
        }
    }

    /// The stand-in's decision for `human`.
    fn stand_in(&self, world: &GridWorld, human: HumanAction, z1: Vec<f32>) -> Decision {
        Decision {
            agent: self.stand_in.action(world, human),
            z1,
            degraded: true,
        }
    }

    /// Decisions for each possible proposal, indexed by `a_H + 1`.
    pub(super) async fn decide_all(&self, at: &Moment<'_>) -> Result<Vec<Decision>, PeerError> {
        let candidates: Vec<HumanAction> =
            std::iter::once(None).chain(Action::ALL.map(Some)).collect();
        if matches!(&self.agent, AgentSource::Model(m) if m.shared) {
            try_join_all(candidates.into_iter().map(|h| self.decide(at, h))).await
        } else {
            // The agent's action does not depend on the proposal; a
            // stand-in's may.
            let d = self.decide(at, None).await?;
            if d.degraded {
                Ok(candidates
                    .into_iter()
                    .map(|h| self.stand_in(at.world, h, d.z1.clone()))
                    .collect())
            } else {
                Ok(vec![d; 5])
            }
        }
    }
}
