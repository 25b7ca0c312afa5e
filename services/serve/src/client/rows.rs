//! What the commands print as JSON lines and CSV rows: one `Serialize` type
//! per record, so both formats and `--json` share one set of field names.

use serde::Serialize;
use tandem_proto::v1;

use tandem_proto::names::name_of;
use tandem_wire::trial::TICK_LABEL;

/// A trial, as `tandem trial … --json` prints it.
#[derive(Debug, Serialize)]
pub struct TrialRow<'a> {
    id: &'a str,
    state: String,
    outcome: String,
    steps: u32,
    agent_version: &'a str,
    seed: u64,
    client: &'a str,
    error: &'a str,
    metrics: MetricsRow,
    conditions: ConditionsRow<'a>,
}

/// What a trial ran under (as the research page's CSV and the Python
/// client's `datastore.trials()` have it).
#[derive(Debug, Serialize)]
struct ConditionsRow<'a> {
    c1: f64,
    c2: f64,
    override_probability: f64,
    human_timeout_ms: u64,
    tick_ms: u64,
    time_scale: f64,
    study: &'a str,
    block: &'a str,
}

/// A trial's metrics.
#[derive(Debug, Serialize)]
struct MetricsRow {
    steps: u32,
    ha_interactions: u32,
    aa_followed: u32,
    r#return: f64,
    success: bool,
}

impl<'a> TrialRow<'a> {
    /// The row of `t`.
    pub fn new(t: &'a v1::Trial) -> Self {
        let m = t.metrics.unwrap_or_default();
        let spec = t.spec.as_ref();
        let assist = spec.and_then(|s| s.assist).unwrap_or_default();
        let label = |key: &str| spec.and_then(|s| s.labels.get(key));
        Self {
            id: &t.id,
            state: name_of::<v1::TrialState>(t.state),
            outcome: name_of::<v1::TrialOutcome>(t.outcome),
            steps: t.steps,
            agent_version: &t.agent_version,
            seed: t.seed,
            client: &t.client,
            error: &t.error,
            conditions: ConditionsRow {
                c1: assist.c1,
                c2: assist.c2,
                // An override asked for without a probability has the default.
                override_probability: match (assist.override_enabled, assist.override_probability) {
                    (false, _) => 0.0,
                    (true, p) if p > 0.0 => p,
                    (true, _) => tandem_env::DEFAULT_OVERRIDE_P,
                },
                human_timeout_ms: spec
                    .and_then(|s| s.human_timeout.as_ref())
                    .map_or(0, tandem_wire::millis_of_duration),
                tick_ms: label(TICK_LABEL).and_then(|v| v.parse().ok()).unwrap_or(0),
                time_scale: spec.map_or(0.0, |s| s.time_scale),
                study: label("study").map_or("", String::as_str),
                block: label("block").map_or("", String::as_str),
            },
            metrics: MetricsRow {
                steps: m.steps,
                ha_interactions: m.ha_interactions,
                aa_followed: m.aa_followed,
                r#return: m.r#return,
                success: m.success,
            },
        }
    }
}

/// A recorded step. The list fields (`s3`, `z1`, `trees`) are `L`: JSON arrays in
/// JSON lines, their JSON text in a CSV cell (CSV has no lists).
#[derive(Debug, Default, Serialize)]
pub struct StepRow<L> {
    trial_id: String,
    step: u32,
    sector: u32,
    ring: u32,
    payload: u32,
    s3: L,
    human_action: i8,
    agent_action: Option<i8>,
    executed_action: i8,
    overridden: bool,
    z1: L,
    r1: i32,
    r2: f64,
    reward: f64,
    event: String,
    terminated: bool,
    truncated: bool,
    time_us: Option<i64>,
    trees: L,
    human: String,
    degraded: bool,
}

impl<L> StepRow<L> {
    /// The row of `s`, by the human `human`, its lists made into `L` by `list`.
    pub fn new(s: &v1::Step, human: &str, list: impl Fn(serde_json::Value) -> L) -> Self {
        let state = s.state.clone().unwrap_or_default();
        Self {
            trial_id: s.trial_id.clone(),
            step: s.step,
            sector: state.sector,
            ring: state.ring,
            payload: state.payload,
            s3: list(serde_json::json!(state.s3)),
            human_action: tandem_proto::action_index(s.human_action()),
            agent_action: (s.agent_action != 0)
                .then(|| tandem_proto::action_index(s.agent_action())),
            executed_action: tandem_proto::action_index(s.executed_action()),
            overridden: s.overridden,
            z1: list(serde_json::json!(s.z1)),
            r1: s.r1,
            r2: s.r2,
            reward: s.reward,
            event: name_of::<v1::Event>(s.event),
            terminated: s.terminated,
            truncated: s.truncated,
            time_us: s.time.as_ref().map(tandem_wire::micros_of_timestamp),
            trees: list(serde_json::json!(s.trees)),
            human: human.to_owned(),
            degraded: s.degraded,
        }
    }
}

/// The CSV header of [`StepRow`], for an export with no rows.
pub fn csv_header() -> Result<String, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(StepRow::<String>::default())?;
    let text = w.into_inner().map_err(|e| e.into_error())?;
    let text = String::from_utf8_lossy(&text);
    Ok(text.lines().next().unwrap_or_default().to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step() -> v1::Step {
        v1::Step {
            trial_id: "t1".to_owned(),
            step: 3,
            human_action: v1::Action::Front as i32,
            executed_action: v1::Action::Left as i32,
            z1: vec![0.5, -1.0],
            trees: vec![1, 0, 2],
            degraded: true,
            ..v1::Step::default()
        }
    }

    #[test]
    fn a_step_is_the_same_record_in_json_and_csv() {
        let json = serde_json::to_value(StepRow::new(&step(), "alice", |l| l)).unwrap();
        assert_eq!(json["z1"], serde_json::json!([0.5, -1.0]));
        assert_eq!(json["agent_action"], serde_json::Value::Null);
        assert_eq!(json["human_action"], 2);
        assert_eq!(json["executed_action"], 0);
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(StepRow::new(&step(), "alice", |l| l.to_string()))
            .unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let mut lines = text.lines();
        let header = lines.next().unwrap();
        assert_eq!(header, csv_header().unwrap());
        let cells: Vec<&str> = header.split(',').collect();
        assert_eq!(cells.len(), 21);
        let row = lines.next().unwrap();
        assert!(row.starts_with("t1,3,"), "{row}");
        assert!(row.contains("\"[1,0,2]\""), "{row}");
        assert!(row.ends_with(",alice,true"), "{row}");
    }
}
