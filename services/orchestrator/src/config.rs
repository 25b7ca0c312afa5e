//! A trial's specification, validated: what `StartTrial` accepts, and what
//! the datastore keeps as the trial's `spec_json`.

use std::collections::BTreeMap;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tandem_env::arm::{MachineConfig, Site};
use tandem_env::human::Preset;
use tandem_env::{AssistConfig, DEFAULT_OVERRIDE_P, GridConfig, GuardRule, Layout};
use tandem_proto::v1;
use tandem_wire::{
    grid_from_wire, grid_to_wire, json_to_struct, preset_from_wire, preset_to_wire,
    r1_scale_from_wire, r1_scale_to_wire, rule_from_wire, rule_to_wire, struct_to_json,
};

use crate::limits;

mod error;
mod fallback;
pub use error::SpecError;
pub use fallback::Fallback;

/// Who proposes `a_H`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HumanConfig {
    /// No human: an autonomous trial.
    None,
    /// A client actor joins with `JoinTrial`.
    Client {
        /// The operator's name for the recordings.
        name: String,
    },
    /// A simulated human of DESIGN §4.
    Preset(Preset),
    /// A replay table of recorded trials.
    Replay {
        /// The recorded trials.
        trial_ids: Vec<String>,
    },
}

impl HumanConfig {
    /// The label recorded with the trial: the preset or operator name.
    pub fn label(&self) -> String {
        match self {
            HumanConfig::None => String::new(),
            HumanConfig::Client { name } => name.clone(),
            HumanConfig::Preset(p) => p.name().to_owned(),
            HumanConfig::Replay { .. } => "replay".to_owned(),
        }
    }
}

/// Who proposes `a_A`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgentConfig {
    /// No agent: a manual trial.
    None,
    /// A model version the agent service serves (`latest` follows it).
    Model {
        /// `name:version`, `name`, or `latest`.
        version: String,
        /// How its preferences become actions.
        #[serde(default)]
        rule: GuardRule,
    },
    /// The exact planner.
    Planner,
}

/// A validated trial specification.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialConfig {
    /// The grid world.
    pub grid: GridConfig,
    /// An explicit layout, flat sector-major; sampled from `seed` when absent.
    pub layout: Option<Vec<u8>>,
    /// Seeds the layout, the simulated human and the override draws.
    pub seed: u64,
    /// The human actor.
    pub human: HumanConfig,
    /// The agent.
    pub agent: AgentConfig,
    /// `c1`, `c2` and override.
    pub assist: AssistConfig,
    /// After this long without a client's action, `a_H = -1`; zero waits.
    pub human_timeout_ms: u64,
    /// Write every step to the datastore.
    pub record: bool,
    /// Record the surrogate optimum's suggestion in manual trials.
    pub record_suggestion: bool,
    /// Free-form labels.
    pub labels: BTreeMap<String, String>,
    /// The joined client may change `assist` during the trial.
    #[serde(default)]
    pub operator_assist: bool,
    /// The machine whose crane times each step (validated against the
    /// grid: it reaches every ring); kept out of `spec_json` when default.
    #[serde(default, skip_serializing_if = "is_default_machine")]
    pub machine: MachineConfig,
    /// Real-time trials: seconds of wall time per second of machine time
    /// after each step (0: not paced by machine time).
    #[serde(default)]
    pub time_scale: f64,
    /// What stands in for the agent while it cannot be reached.
    #[serde(default)]
    pub fallback: Fallback,
}

fn is_default_machine(m: &MachineConfig) -> bool {
    *m == MachineConfig::default()
}

/// Longest accepted human timeout.
const MAX_HUMAN_TIMEOUT: Duration = Duration::from_secs(3600);

/// Largest accepted `time_scale` (a hundred times slower than the machine).
const MAX_TIME_SCALE: f64 = 100.0;

/// The layout a spec names (its trees per cell), checked against `grid`.
fn layout_from_wire(
    grid: &GridConfig,
    layout: Option<&v1::Layout>,
) -> Result<Option<Vec<u8>>, SpecError> {
    Ok(match layout {
        Some(l) => {
            let trees = l
                .trees
                .iter()
                .map(|&t| {
                    u8::try_from(t).map_err(|_| SpecError::Layout(format!("{t} trees in one cell")))
                })
                .collect::<Result<Vec<u8>, SpecError>>()?;
            Layout::from_flat(grid, trees.clone()).map_err(|e| SpecError::Layout(e.to_string()))?;
            Some(trees)
        }
        None => None,
    })
}

/// Where a spec's `a_H` comes from.
fn human_from_wire(spec: &v1::TrialSpec) -> Result<HumanConfig, SpecError> {
    Ok(match spec.human.as_ref().and_then(|h| h.kind.as_ref()) {
        None => HumanConfig::None,
        Some(v1::human_spec::Kind::Client(c)) => HumanConfig::Client {
            name: limits::name("human.client.name", &c.name)?.to_owned(),
        },
        Some(v1::human_spec::Kind::Preset(p)) => {
            HumanConfig::Preset(preset_from_wire(*p).ok_or(SpecError::Preset(*p))?)
        }
        Some(v1::human_spec::Kind::Replay(r)) => {
            if r.trial_ids.is_empty() {
                return Err(SpecError::NoReplayTrials);
            }
            limits::ids("human.replay", &r.trial_ids)?;
            HumanConfig::Replay {
                trial_ids: r.trial_ids.clone(),
            }
        }
    })
}

/// Where a spec's `a_A` comes from.
fn agent_from_wire(spec: &v1::TrialSpec) -> Result<AgentConfig, SpecError> {
    Ok(match spec.agent.as_ref().and_then(|a| a.kind.as_ref()) {
        None => AgentConfig::None,
        Some(v1::agent_spec::Kind::Planner(true)) => AgentConfig::Planner,
        Some(v1::agent_spec::Kind::Planner(false)) => AgentConfig::None,
        Some(v1::agent_spec::Kind::ModelVersion(v)) => AgentConfig::Model {
            version: if v.is_empty() {
                tandem_wire::trial::LATEST.to_owned()
            } else {
                limits::name("agent.model_version", v)?.to_owned()
            },
            rule: rule_from_wire(spec.agent.as_ref().map_or(0, |a| a.rule))
                .map_err(SpecError::Rule)?,
        },
    })
}

/// A spec's human timeout: none (zero), or at most [`MAX_HUMAN_TIMEOUT`].
fn timeout_from_wire(timeout: Option<&prost_types::Duration>) -> Result<Duration, SpecError> {
    let timeout = match timeout {
        None => Duration::ZERO,
        Some(d) if d.seconds < 0 || d.nanos < 0 => {
            return Err(SpecError::NegativeTimeout);
        }
        Some(d) => Duration::new(d.seconds as u64, d.nanos as u32),
    };
    if timeout > MAX_HUMAN_TIMEOUT {
        return Err(SpecError::LongTimeout {
            asked: timeout,
            max: MAX_HUMAN_TIMEOUT,
        });
    }
    Ok(timeout)
}

/// A spec's machine (the default one when it names none), checked to make
/// a site of `grid`.
fn machine_from_wire(
    grid: &GridConfig,
    machine: Option<&prost_types::Struct>,
) -> Result<MachineConfig, SpecError> {
    let machine = match machine {
        None => MachineConfig::default(),
        Some(m) => serde_json::from_value(struct_to_json(m))
            .map_err(|e| SpecError::Machine(e.to_string()))?,
    };
    Site::new(grid, machine).map_err(|e| SpecError::Machine(e.to_string()))?;
    Ok(machine)
}

impl TrialConfig {
    /// Validates a wire specification; `seed` is used when it names none.
    ///
    /// # Errors
    /// A [`SpecError`] saying what is wrong.
    pub fn from_proto(spec: &v1::TrialSpec, fresh_seed: u64) -> Result<Self, SpecError> {
        let grid = grid_from_wire(spec.grid.as_ref())?;
        let layout = layout_from_wire(&grid, spec.layout.as_ref())?;
        let human = human_from_wire(spec)?;
        let agent = agent_from_wire(spec)?;
        if human == HumanConfig::None && agent == AgentConfig::None {
            return Err(SpecError::NoActor);
        }
        let assist = match &spec.assist {
            None => AssistConfig::default(),
            Some(a) => assist_from_proto(a)?,
        };
        let timeout = timeout_from_wire(spec.human_timeout.as_ref())?;
        let machine = machine_from_wire(&grid, spec.machine.as_ref())?;
        if !(0.0..=MAX_TIME_SCALE).contains(&spec.time_scale) {
            return Err(SpecError::TimeScale {
                asked: spec.time_scale,
                max: MAX_TIME_SCALE,
            });
        }
        limits::labels(&spec.labels)?;
        let fallback = Fallback::from_wire(spec.fallback)?;
        Ok(Self {
            grid,
            layout,
            seed: spec.seed.unwrap_or(fresh_seed),
            human,
            agent,
            assist,
            human_timeout_ms: timeout.as_millis() as u64,
            record: spec.record,
            record_suggestion: spec.record_suggestion,
            labels: spec.labels.clone().into_iter().collect(),
            operator_assist: spec.operator_assist,
            machine,
            time_scale: spec.time_scale,
            fallback,
        })
    }

    /// The trial's kind.
    pub fn kind(&self) -> v1::TrialKind {
        match (&self.human, &self.agent) {
            (_, AgentConfig::None) => v1::TrialKind::Manual,
            (HumanConfig::None, _) => v1::TrialKind::Autonomous,
            _ => v1::TrialKind::Shared,
        }
    }

    /// The machine on this trial's grid (validated when the configuration
    /// was made, so it only fails for a configuration built by hand).
    ///
    /// # Errors
    /// The machine's [`tandem_env::arm::ArmError`].
    pub fn site(&self) -> Result<Site, tandem_env::arm::ArmError> {
        Site::new(&self.grid, self.machine)
    }

    /// The human timeout, `None` for lockstep.
    pub fn human_timeout(&self) -> Option<Duration> {
        (self.human_timeout_ms > 0).then(|| Duration::from_millis(self.human_timeout_ms))
    }

    /// The wire form (the layout as given, the seed as used).
    pub fn to_proto(&self) -> v1::TrialSpec {
        let human = match &self.human {
            HumanConfig::None => None,
            HumanConfig::Client { name } => Some(v1::human_spec::Kind::Client(v1::ClientHuman {
                name: name.clone(),
            })),
            HumanConfig::Preset(p) => Some(v1::human_spec::Kind::Preset(preset_to_wire(*p) as i32)),
            HumanConfig::Replay { trial_ids } => {
                Some(v1::human_spec::Kind::Replay(v1::ReplayHuman {
                    trial_ids: trial_ids.clone(),
                }))
            }
        };
        let (agent, rule) = match &self.agent {
            AgentConfig::None => (None, v1::AgentRule::Unspecified),
            AgentConfig::Model { version, rule } => (
                Some(v1::agent_spec::Kind::ModelVersion(version.clone())),
                rule_to_wire(*rule),
            ),
            AgentConfig::Planner => (
                Some(v1::agent_spec::Kind::Planner(true)),
                v1::AgentRule::Unspecified,
            ),
        };
        v1::TrialSpec {
            grid: Some(grid_to_wire(&self.grid)),
            layout: self.layout.as_ref().map(|t| v1::Layout {
                trees: t.iter().map(|&v| u32::from(v)).collect(),
            }),
            seed: Some(self.seed),
            human: human.map(|k| v1::HumanSpec { kind: Some(k) }),
            agent: agent.map(|k| v1::AgentSpec {
                kind: Some(k),
                rule: rule as i32,
            }),
            assist: Some(assist_to_proto(&self.assist)),
            human_timeout: self
                .human_timeout()
                .and_then(|d| prost_types::Duration::try_from(d).ok()),
            record: self.record,
            record_suggestion: self.record_suggestion,
            labels: self.labels.clone().into_iter().collect(),
            operator_assist: self.operator_assist,
            // Absent is the default machine: most trials carry nothing.
            machine: (self.machine != MachineConfig::default())
                .then(|| serde_json::to_value(self.machine).ok())
                .flatten()
                .and_then(json_to_struct),
            time_scale: self.time_scale,
            fallback: self.fallback.to_wire() as i32,
        }
    }
}

/// Validated autonomy settings from the wire; an enabled override with
/// probability 0 takes the default probability (DESIGN §3).
///
/// # Errors
/// [`SpecError::Assist`] saying what is wrong.
pub fn assist_from_proto(a: &v1::AssistSettings) -> Result<AssistConfig, SpecError> {
    let assist = AssistConfig {
        c1: a.c1,
        c2: a.c2,
        override_p: a
            .override_enabled
            .then_some(if a.override_probability == 0.0 {
                DEFAULT_OVERRIDE_P
            } else {
                a.override_probability
            }),
        r1_scale: r1_scale_from_wire(a.r1_scale)
            .map_err(|v| SpecError::Assist(format!("unknown r1_scale {v}")))?
            .unwrap_or_default(),
    };
    assist
        .validate()
        .map_err(|e| SpecError::Assist(e.to_string()))?;
    Ok(assist)
}

/// The wire form of autonomy settings.
pub fn assist_to_proto(a: &AssistConfig) -> v1::AssistSettings {
    v1::AssistSettings {
        c1: a.c1,
        c2: a.c2,
        override_enabled: a.override_p.is_some(),
        override_probability: a.override_p.unwrap_or(0.0),
        r1_scale: r1_scale_to_wire(Some(a.r1_scale)) as i32,
    }
}

#[cfg(test)]
mod tests;
