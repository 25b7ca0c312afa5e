//! What the datastore keeps.

use tandem_env::{EpisodeMetrics, Observation, OptionStep};
use tandem_proto::v1;

/// A trial as recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialRow {
    /// Trial id.
    pub id: String,
    /// Manual, shared or autonomous.
    pub kind: v1::TrialKind,
    /// The human's label (preset or operator name; empty without a human).
    pub human: String,
    /// The agent's model version (empty without an agent).
    pub agent_version: String,
    /// The trial's specification, as JSON.
    pub spec_json: String,
    /// The layout played, flat sector-major.
    pub layout: Vec<u8>,
    /// Start time, µs since the epoch.
    pub started_us: i64,
    /// End time, once ended.
    pub ended_us: Option<i64>,
    /// How it ended, once ended.
    pub outcome: Option<v1::TrialOutcome>,
    /// The episode's metrics, once ended.
    pub metrics: Option<EpisodeMetrics>,
    /// Why it ended early, when it did (a peer failed, its orchestrator
    /// stopped).
    pub error: Option<String>,
}

/// How a recorded trial ended.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialEnd {
    /// Trial id.
    pub id: String,
    /// When it ended (µs since the Unix epoch).
    pub ended_us: i64,
    /// Goal, trapped, truncated or terminated.
    pub outcome: v1::TrialOutcome,
    /// Its episode metrics.
    pub metrics: EpisodeMetrics,
    /// Why it ended early; empty when it ended by the rules or was
    /// terminated.
    pub error: String,
}

/// One recorded step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRow {
    /// The trial.
    pub trial_id: String,
    /// Step index from 0.
    pub step: u32,
    /// `s_RP` the actors acted in.
    pub state: Observation,
    /// Trees after the step, flat.
    pub trees: Vec<u8>,
    /// The state after the step (none in rows recorded before it was kept).
    pub after: Option<Observation>,
    /// The step as options, timed by the crane (none in rows recorded
    /// before options existed).
    pub options: Option<OptionStep>,
    /// `a_H`, -1 for none.
    pub human_action: i8,
    /// `a_A`, if there was an agent.
    pub agent_action: Option<i8>,
    /// The executed action.
    pub executed_action: i8,
    /// Whether the human's action overrode the agent's.
    pub overridden: bool,
    /// `z1` the agent saw.
    pub z1: Vec<f32>,
    /// Grid reward `R1`.
    pub r1: i32,
    /// Agreement reward `R2`.
    pub r2: f64,
    /// `c1 R1 + c2 R2`.
    pub reward: f64,
    /// What the step did.
    pub event: v1::Event,
    /// The episode terminated at this step.
    pub terminated: bool,
    /// The episode was truncated at this step.
    pub truncated: bool,
    /// When the step happened, µs since the epoch.
    pub time_us: i64,
    /// The agent or the encoder could not be reached: the trial's fallback
    /// stood in, or the agent saw `z1 = 0`.
    pub degraded: bool,
}

impl StepRow {
    /// The metrics of an episode from its recorded steps, by the rules the
    /// trial runner keeps them (a manual trial records its surrogate's
    /// suggestion as the agent's action): for trials that never ended.
    pub fn metrics(steps: &[StepRow]) -> EpisodeMetrics {
        let mut m = EpisodeMetrics::default();
        for s in steps {
            m.steps += 1;
            if s.human_action >= 0 {
                m.ha_interactions += 1;
                m.aa_followed += u32::from(s.agent_action == Some(s.human_action));
            }
            m.return_ += s.reward;
            m.score += i64::from(s.r1);
            m.success |= s.event == v1::Event::Goal;
            m.machine_time_s += s.options.as_ref().map_or(0.0, OptionStep::duration);
        }
        m
    }
}

/// What the datastore holds of one trial's steps: an integrity check (a
/// trial without loss or duplicates has `rows == distinct == last + 1`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StepCount {
    /// The trial.
    pub trial_id: String,
    /// Step rows stored.
    pub rows: u64,
    /// Distinct step numbers among them.
    pub distinct: u64,
    /// The highest step number.
    pub last: u32,
}

/// Which trials to list; every set field must match.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrialFilter {
    /// Started at or after (µs).
    pub started_after_us: Option<i64>,
    /// Started before (µs).
    pub started_before_us: Option<i64>,
    /// Trial kind.
    pub kind: Option<v1::TrialKind>,
    /// Human label.
    pub human: Option<String>,
    /// Agent model version.
    pub agent_version: Option<String>,
    /// At most this many, newest first (all when `None`).
    pub limit: Option<u32>,
}
