//! What the agent does at a step: `z1` from the encoder, `a_A` from the
//! agent (or the planner), the stand-in's action when a peer cannot be
//! reached, and, for a client actor, the decision for each possible key.

use std::collections::VecDeque;

use futures_util::future::try_join_all;
use tandem_env::{
    Action, HumanAction, Z1_LEN, assist_feature_len, write_assist_features, write_features,
};
use tandem_proto::v1;
use tandem_proto::wire::human_to_wire;

use super::AgentSource;
use super::runner::Runner;
use crate::peers::unreachable;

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

impl Runner {
    /// `z1` and `a_A` for one proposal.
    pub(super) async fn decide(
        &self,
        human: HumanAction,
        past: &VecDeque<v1::HistoryStep>,
        current: &v1::HistoryStep,
    ) -> Result<Decision, tonic::Status> {
        match &self.agent {
            AgentSource::None => Ok(Decision {
                agent: None,
                z1: Vec::new(),
                degraded: false,
            }),
            AgentSource::Planner(solution) => Ok(Decision {
                agent: solution.best_action(&self.world),
                z1: Vec::new(),
                degraded: false,
            }),
            AgentSource::Model(model) if !model.shared => {
                let mut features = vec![0.0; self.world.config().feature_len()];
                write_features(&self.world, &mut features);
                self.ask_agent(features, &model.pin, human, Vec::new(), false)
                    .await
            }
            AgentSource::Model(model) => {
                let mut history = Vec::with_capacity(past.len() + 1);
                history.extend(past.iter().cloned());
                history.push(v1::HistoryStep {
                    human_action: human_to_wire(human) as i32,
                    ..current.clone()
                });
                // Without the encoder the agent still decides, on z1 = 0.
                let (z1, lost_encoder) = match self.peers.encode(history).await {
                    Ok(z1) => (z1, false),
                    Err(e) if unreachable(&e) => ([0.0; Z1_LEN], true),
                    Err(e) => return Err(e),
                };
                let mut features = vec![0.0; assist_feature_len(&self.world)];
                write_assist_features(&self.world, &z1, human, &mut features);
                self.ask_agent(features, &model.pin, human, z1.to_vec(), lost_encoder)
                    .await
            }
        }
    }

    /// The agent's decision on `features`, or the stand-in's for `human`
    /// when the agent cannot be reached.
    async fn ask_agent(
        &self,
        features: Vec<f32>,
        pin: &str,
        human: HumanAction,
        z1: Vec<f32>,
        degraded: bool,
    ) -> Result<Decision, tonic::Status> {
        match self.peers.decide(features, pin).await {
            Ok(preference) => Ok(Decision {
                agent: Some(self.guard.choose(self.world.position(), &preference)),
                z1,
                degraded,
            }),
            Err(e) if unreachable(&e) => Ok(self.stand_in(human, z1)),
            Err(e) => Err(e),
        }
    }

    /// The stand-in's decision for `human`.
    pub(super) fn stand_in(&self, human: HumanAction, z1: Vec<f32>) -> Decision {
        Decision {
            agent: self.stand_in.action(&self.world, human),
            z1,
            degraded: true,
        }
    }

    /// Decisions for each possible proposal, indexed by `a_H + 1`.
    pub(super) async fn decide_all(
        &self,
        past: &VecDeque<v1::HistoryStep>,
        current: &v1::HistoryStep,
    ) -> Result<Vec<Decision>, tonic::Status> {
        let candidates: Vec<HumanAction> =
            std::iter::once(None).chain(Action::ALL.map(Some)).collect();
        if matches!(&self.agent, AgentSource::Model(m) if m.shared) {
            try_join_all(
                candidates
                    .into_iter()
                    .map(|h| self.decide(h, past, current)),
            )
            .await
        } else {
            // The agent's action does not depend on the proposal; a
            // stand-in's may.
            let d = self.decide(None, past, current).await?;
            if d.degraded {
                Ok(candidates
                    .into_iter()
                    .map(|h| self.stand_in(h, d.z1.clone()))
                    .collect())
            } else {
                Ok(vec![d; 5])
            }
        }
    }
}
