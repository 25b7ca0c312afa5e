//! The one way to ask for a trial: who sits in each seat, typed, and the
//! wire [`v1::TrialSpec`] built from it. The lobby's trial request, a
//! study's blocks, the CLI's `tandem trial start` and the trainer's test
//! trials all ask through [`TrialRequest`], so the names a trial's agent
//! defaults to (`latest`, `pretrain`) and the real-time timing rule are
//! written here once.

use std::time::Duration;

use tandem_env::GuardRule;
use tandem_env::human::Preset;

use crate::{preset_to_wire, rule_to_wire};
use tandem_proto::v1;

/// The trial label that says a real-time trial's step period (ms), so that
/// the trial's listing and exports tell its timing apart from lockstep's.
pub const TICK_LABEL: &str = "tick_ms";

/// How long past a real-time tick the orchestrator waits before it counts
/// no action by itself (a page that dropped), ms: a real-time trial's human
/// timeout is its tick plus this.
pub const REALTIME_GRACE_MS: u64 = 2000;

/// The agent version that follows the live shared policy (`π_sh`): the
/// agent service resolves it at each trial's start.
pub const LATEST: &str = "latest";

/// The model the agent alone plays: the Stage I policy, which never sees a
/// human (`π_A`), at its live version.
pub const ALONE: &str = "pretrain";

/// How a caller names the planner as a trial's agent, and how a trial
/// started with it names its agent.
pub const PLANNER: &str = "planner";

/// How a caller names no agent at all (a manual trial).
pub const NO_AGENT: &str = "none";

/// Who proposes `a_A`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AgentSource {
    /// No agent: a manual trial (its suggestion may still be recorded).
    None,
    /// The exact planner, solved at the trial's start.
    Planner,
    /// The live shared policy, whatever version is live when it starts.
    Live,
    /// The live Stage I policy: the agent alone, blind to the human.
    Alone,
    /// A version named by the caller: `shared:2`, `pretrain:1`, `shared`.
    Pinned(String),
}

impl AgentSource {
    /// The agent a caller names: `none`, `planner`, `latest`, `pretrain`,
    /// or any other model version (`shared:2`). `None` for a blank name:
    /// the caller's default (see [`AgentSource::default_for`]).
    pub fn named(name: &str) -> Option<Self> {
        Some(match name.trim() {
            "" => return None,
            NO_AGENT => Self::None,
            PLANNER => Self::Planner,
            LATEST => Self::Live,
            ALONE => Self::Alone,
            version => Self::Pinned(version.to_owned()),
        })
    }

    /// The agent of a trial whose caller names none: the live shared
    /// policy beside a human, the agent alone without one.
    pub fn default_for(human: &HumanSource) -> Self {
        if *human == HumanSource::None {
            Self::Alone
        } else {
            Self::Live
        }
    }

    /// The wire form; `None` for no agent.
    pub fn to_wire(&self) -> Option<v1::agent_spec::Kind> {
        let version = |v: &str| Some(v1::agent_spec::Kind::ModelVersion(v.to_owned()));
        match self {
            Self::None => None,
            Self::Planner => Some(v1::agent_spec::Kind::Planner(true)),
            Self::Live => version(LATEST),
            Self::Alone => version(ALONE),
            Self::Pinned(v) => version(v),
        }
    }
}

/// Who proposes `a_H`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HumanSource {
    /// No human: an autonomous trial.
    None,
    /// A client actor joins with `JoinTrial`, under this operator name.
    Client(String),
    /// A simulated human of DESIGN §4.
    Preset(Preset),
    /// The human actions of these recorded trials, replayed.
    Replay(Vec<String>),
}

impl HumanSource {
    /// The wire form; `None` for no human.
    pub fn to_wire(&self) -> Option<v1::human_spec::Kind> {
        Some(match self {
            Self::None => return None,
            Self::Client(name) => {
                v1::human_spec::Kind::Client(v1::ClientHuman { name: name.clone() })
            }
            Self::Preset(p) => v1::human_spec::Kind::Preset(preset_to_wire(*p) as i32),
            Self::Replay(ids) => v1::human_spec::Kind::Replay(v1::ReplayHuman {
                trial_ids: ids.clone(),
            }),
        })
    }
}

/// A trial to start, built field by field; [`TrialRequest::build`] gives
/// the spec `StartTrial` takes. Whatever is not set is the platform's
/// default (DESIGN §3's c, lockstep without a timeout, not recorded).
#[derive(Debug, Clone)]
#[must_use]
pub struct TrialRequest {
    spec: v1::TrialSpec,
}

impl TrialRequest {
    /// A trial of `human` and `agent`.
    pub fn new(human: &HumanSource, agent: &AgentSource) -> Self {
        Self {
            spec: v1::TrialSpec {
                human: human.to_wire().map(|k| v1::HumanSpec { kind: Some(k) }),
                agent: agent.to_wire().map(|k| v1::AgentSpec {
                    kind: Some(k),
                    rule: v1::AgentRule::Unspecified as i32,
                }),
                ..v1::TrialSpec::default()
            },
        }
    }

    /// How a model agent acts on its policy (ignored without one).
    pub fn rule(mut self, rule: GuardRule) -> Self {
        if let Some(agent) = &mut self.spec.agent {
            agent.rule = rule_to_wire(rule) as i32;
        }
        self
    }

    /// The seed of the layout, the simulated human and the override;
    /// random when `None`.
    pub fn seed(mut self, seed: Option<u64>) -> Self {
        self.spec.seed = seed;
        self
    }

    /// A fixed start layout instead of one drawn from the seed.
    pub fn layout(mut self, layout: Option<v1::Layout>) -> Self {
        self.spec.layout = layout;
        self
    }

    /// The assistance settings (c1, c2, override, R1's unit).
    pub fn assist(mut self, assist: Option<v1::AssistSettings>) -> Self {
        self.spec.assist = assist;
        self
    }

    /// A lockstep trial: the human has `timeout` to act (`None`: the
    /// orchestrator waits for the client).
    pub fn lockstep(mut self, timeout: Option<Duration>) -> Self {
        self.spec.human_timeout = timeout.and_then(|d| prost_types::Duration::try_from(d).ok());
        self
    }

    /// A real-time trial stepping every `tick_ms`: the human's timeout is
    /// the tick plus [`REALTIME_GRACE_MS`], and the [`TICK_LABEL`] says the
    /// timing.
    pub fn realtime(self, tick_ms: u64) -> Self {
        let mut request = self.lockstep(Some(Duration::from_millis(tick_ms + REALTIME_GRACE_MS)));
        request
            .spec
            .labels
            .insert(TICK_LABEL.to_owned(), tick_ms.to_string());
        request
    }

    /// Whether the trial's steps go to the datastore.
    pub fn record(mut self, record: bool) -> Self {
        self.spec.record = record;
        self
    }

    /// Whether a trial without an agent records the agent's suggestion.
    pub fn record_suggestion(mut self, record: bool) -> Self {
        self.spec.record_suggestion = record;
        self
    }

    /// Whether the operator may change the assistance during the trial.
    pub fn operator_assist(mut self, adjustable: bool) -> Self {
        self.spec.operator_assist = adjustable;
        self
    }

    /// Real time per unit of machine time (0: the platform's default).
    pub fn time_scale(mut self, scale: f64) -> Self {
        self.spec.time_scale = scale;
        self
    }

    /// What stands in for the agent while it cannot be reached.
    pub fn fallback(mut self, fallback: v1::Fallback) -> Self {
        self.spec.fallback = fallback as i32;
        self
    }

    /// A label; a later one of the same key replaces it.
    pub fn label(mut self, key: impl Into<String>, value: impl Into<String>) -> Self {
        self.spec.labels.insert(key.into(), value.into());
        self
    }

    /// Labels, in order; later keys replace earlier ones.
    pub fn labels<K: Into<String>, V: Into<String>>(
        self,
        labels: impl IntoIterator<Item = (K, V)>,
    ) -> Self {
        labels
            .into_iter()
            .fold(self, |request, (k, v)| request.label(k, v))
    }

    /// The spec `StartTrial` takes.
    pub fn build(self) -> v1::TrialSpec {
        self.spec
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn version(spec: &v1::TrialSpec) -> Option<&str> {
        match spec.agent.as_ref()?.kind.as_ref()? {
            v1::agent_spec::Kind::ModelVersion(v) => Some(v),
            v1::agent_spec::Kind::Planner(_) => Some("<planner>"),
        }
    }

    #[test]
    fn a_named_agent_is_the_source_it_names_and_a_blank_one_the_default() {
        assert_eq!(AgentSource::named(" none "), Some(AgentSource::None));
        assert_eq!(AgentSource::named("planner"), Some(AgentSource::Planner));
        assert_eq!(AgentSource::named("latest"), Some(AgentSource::Live));
        assert_eq!(AgentSource::named("pretrain"), Some(AgentSource::Alone));
        assert_eq!(
            AgentSource::named(" shared:2"),
            Some(AgentSource::Pinned("shared:2".into()))
        );
        assert_eq!(AgentSource::named("  "), None);
        let client = HumanSource::Client("ada".into());
        assert_eq!(AgentSource::default_for(&client), AgentSource::Live);
        assert_eq!(
            AgentSource::default_for(&HumanSource::None),
            AgentSource::Alone
        );
    }

    #[test]
    fn each_agent_source_asks_for_what_the_orchestrator_resolves() {
        let spec = |agent| TrialRequest::new(&HumanSource::None, &agent).build();
        assert_eq!(version(&spec(AgentSource::Live)), Some("latest"));
        assert_eq!(version(&spec(AgentSource::Alone)), Some("pretrain"));
        assert_eq!(version(&spec(AgentSource::Planner)), Some("<planner>"));
        assert_eq!(
            version(&spec(AgentSource::Pinned("shared:3".into()))),
            Some("shared:3")
        );
        assert_eq!(spec(AgentSource::None).agent, None);
    }

    #[test]
    fn a_realtime_trial_waits_a_tick_and_the_grace_and_says_its_tick() {
        let spec = TrialRequest::new(&HumanSource::Client("ada".into()), &AgentSource::Live)
            .realtime(250)
            .build();
        let timeout = spec.human_timeout.expect("a timeout");
        assert_eq!(
            Duration::try_from(timeout).unwrap(),
            Duration::from_millis(250 + REALTIME_GRACE_MS)
        );
        assert_eq!(spec.labels[TICK_LABEL], "250");
        let lockstep = TrialRequest::new(&HumanSource::Client("ada".into()), &AgentSource::Live)
            .lockstep(None)
            .build();
        assert_eq!(lockstep.human_timeout, None);
        assert!(!lockstep.labels.contains_key(TICK_LABEL));
    }

    #[test]
    fn the_rule_goes_with_an_agent_and_the_humans_kind_with_the_human() {
        let spec = TrialRequest::new(
            &HumanSource::Preset(Preset::Random),
            &AgentSource::Pinned("shared:1".into()),
        )
        .rule(GuardRule::Greedy)
        .build();
        assert_eq!(spec.agent.unwrap().rule, v1::AgentRule::Greedy as i32);
        assert_eq!(
            spec.human.unwrap().kind,
            Some(v1::human_spec::Kind::Preset(v1::HumanPreset::Random as i32))
        );
        let manual = TrialRequest::new(&HumanSource::Client("ada".into()), &AgentSource::None)
            .rule(GuardRule::Greedy)
            .build();
        assert_eq!(manual.agent, None);
        let replay =
            TrialRequest::new(&HumanSource::Replay(vec!["t1".into()]), &AgentSource::Live).build();
        assert_eq!(
            replay.human.unwrap().kind,
            Some(v1::human_spec::Kind::Replay(v1::ReplayHuman {
                trial_ids: vec!["t1".into()]
            }))
        );
    }

    #[test]
    fn later_labels_replace_earlier_ones() {
        let spec = TrialRequest::new(&HumanSource::None, &AgentSource::Alone)
            .labels([("a", "1"), ("b", "2")])
            .label("a", "3")
            .build();
        assert_eq!(spec.labels.len(), 2);
        assert_eq!(spec.labels["a"], "3");
    }
}
