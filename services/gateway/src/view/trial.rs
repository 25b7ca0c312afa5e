//! A wire trial as the pages show it: its mode, who its human, agent and
//! operator are (a study participant by alias), its metrics and settings.

use tandem_env::manual_tick_limit;
use tandem_proto::names::name_of;
use tandem_proto::v1;
use tandem_wire::grid_from_wire;
use tandem_wire::trial::TICK_LABEL;

use super::{AssistView, MetricsView, Mode, TrialView, alias};

/// The kind of trial a human and an agent make, as the pages name it.
fn mode_of(human: Option<&v1::human_spec::Kind>, agent: bool) -> Mode {
    match (human, agent) {
        (Some(v1::human_spec::Kind::Client(_)), false) => Mode::Manual,
        (Some(v1::human_spec::Kind::Client(_)), true) => Mode::Shared,
        (None, _) => Mode::Autonomous,
        // A replay or preset without an agent is a simulated manual trial.
        (Some(_), _) => Mode::Simulated,
    }
}

/// Who the human is, as the pages name it: a preset's name, `replay`, a
/// study participant's alias, or the client's name.
fn human_name(human: Option<&v1::human_spec::Kind>, participant: Option<&str>) -> String {
    match human {
        Some(v1::human_spec::Kind::Preset(p)) => v1::HumanPreset::try_from(*p)
            .map(|p| {
                p.as_str_name()
                    .trim_start_matches("HUMAN_PRESET_")
                    .to_lowercase()
                    .replace('_', "-")
            })
            .unwrap_or_default(),
        Some(v1::human_spec::Kind::Replay(_)) => "replay".to_owned(),
        Some(v1::human_spec::Kind::Client(_)) if participant.is_some() => {
            participant.unwrap_or_default().to_owned()
        }
        Some(v1::human_spec::Kind::Client(c)) => c.name.clone(),
        None => String::new(),
    }
}

/// Who the agent is: the planner, or the model version it serves (the one
/// resolved at the start, `version`, when known).
fn agent_name(agent: Option<&v1::agent_spec::Kind>, version: &str) -> String {
    match agent {
        Some(v1::agent_spec::Kind::Planner(_)) => tandem_wire::trial::PLANNER.to_owned(),
        Some(v1::agent_spec::Kind::ModelVersion(_)) if !version.is_empty() => version.to_owned(),
        Some(v1::agent_spec::Kind::ModelVersion(v)) => v.clone(),
        None => String::new(),
    }
}

/// Who operates trial `t`: a participant by alias, the joined client, the
/// operator label, or the client human's name.
fn operator(
    t: &v1::Trial,
    participant: Option<&str>,
    human: Option<&v1::human_spec::Kind>,
) -> String {
    let label = t.spec.as_ref().and_then(|s| s.labels.get("operator"));
    if let Some(alias) = participant {
        alias.to_owned()
    } else if !t.client.is_empty() {
        t.client.clone()
    } else if let Some(name) = label {
        name.clone()
    } else if let Some(v1::human_spec::Kind::Client(c)) = human {
        c.name.clone()
    } else {
        String::new()
    }
}

impl MetricsView {
    /// The view of a trial's metrics `m` in a trial of `mode` (a manual
    /// trial has no follow rate: nobody follows the suggestion).
    fn new(m: &v1::EpisodeMetrics, mode: Mode) -> Self {
        Self {
            steps: m.steps,
            ha_interactions: m.ha_interactions,
            aa_followed: m.aa_followed,
            follow_rate: (mode != Mode::Manual && m.ha_interactions > 0)
                .then(|| f64::from(m.aa_followed) / f64::from(m.ha_interactions)),
            ret: m.r#return,
            success: m.success,
            machine_time_s: m.machine_time_s,
            score: m.score,
        }
    }
}

impl TrialView {
    /// The view of a wire trial.
    pub fn new(t: &v1::Trial) -> Self {
        let spec = t.spec.clone().unwrap_or_default();
        let grid = spec.grid.unwrap_or_default();
        let human = spec.human.and_then(|h| h.kind);
        let agent = spec.agent.and_then(|a| a.kind);
        let mode = mode_of(human.as_ref(), agent.is_some());
        // A study participant is named by their alias wherever the trial
        // would name them (the code is their link's credential).
        let participant = spec.labels.get("participant").map(|code| alias(code));
        let human_name = human_name(human.as_ref(), participant.as_deref());
        let agent_name = agent_name(agent.as_ref(), &t.agent_version);
        let operator = operator(t, participant.as_deref(), human.as_ref());
        let m = t.metrics.unwrap_or_default();
        let a = spec.assist.unwrap_or_default();
        let label = |key: &str| spec.labels.get(key);
        // The orchestrator validated the grid when the trial started.
        let config = grid_from_wire(Some(&grid)).unwrap_or_default();
        let tick_limit = if agent.is_none() {
            manual_tick_limit(&config)
        } else {
            config.max_steps
        };
        Self {
            id: t.id.clone(),
            mode,
            state: match v1::TrialState::try_from(t.state).unwrap_or_default() {
                v1::TrialState::WaitingForHuman => "waiting",
                v1::TrialState::Running => "running",
                v1::TrialState::Ended | v1::TrialState::Unspecified => "ended",
            },
            outcome: name_of::<v1::TrialOutcome>(t.outcome),
            operator,
            joined: !t.client.is_empty(),
            human: human_name,
            agent: agent_name,
            steps: t.steps,
            metrics: MetricsView::new(&m, mode),
            created_ms: t
                .created
                .as_ref()
                .map_or(0, tandem_wire::millis_of_timestamp),
            n_c: u32::from(config.n_c),
            n_r: u32::from(config.n_r),
            p_max: u32::from(config.p_max),
            max_steps: config.max_steps,
            tick_limit,
            human_timeout_ms: spec
                .human_timeout
                .as_ref()
                .map_or(0, tandem_wire::millis_of_duration),
            time_scale: spec.time_scale,
            assist: AssistView::new(&a, spec.operator_assist),
            record: spec.record,
            error: t.error.clone(),
            seed: t.seed,
            tick_ms: label(TICK_LABEL).and_then(|v| v.parse().ok()).unwrap_or(0),
            study: label("study").cloned().unwrap_or_default(),
            block: label("block").cloned().unwrap_or_default(),
        }
    }
}
