//! Unit tests of `api`.

use tandem_proto::wire::duration_from_millis;

use super::*;

fn req(mode: Mode) -> StartTrial {
    serde_json::from_value(serde_json::json!({
        "mode": match mode {
            Mode::Manual => "manual",
            Mode::Shared => "shared",
            Mode::Simulated => "simulated",
            Mode::Autonomous => "autonomous",
        },
        "operator": "ada"
    }))
    .unwrap()
}

#[test]
fn modes_become_the_right_actors() {
    let (spec, op, timing) = spec_of(&req(Mode::Manual)).unwrap();
    assert_eq!(op.as_deref(), Some("ada"));
    assert_eq!(timing, Timing::Lockstep);
    assert!(spec.agent.is_none() && spec.record && spec.record_suggestion);
    assert!(!spec.operator_assist);
    assert_eq!(spec.labels["operator"], "ada");
    let (spec, _, _) = spec_of(&req(Mode::Shared)).unwrap();
    assert_eq!(
        spec.agent.unwrap().kind,
        Some(v1::agent_spec::Kind::ModelVersion("latest".into()))
    );
    assert!(spec.operator_assist);
    let (spec, _, _) = spec_of(&req(Mode::Simulated)).unwrap();
    assert_eq!(
        spec.human.unwrap().kind,
        Some(v1::human_spec::Kind::Preset(v1::HumanPreset::Medium as i32))
    );
    let (spec, _, _) = spec_of(&req(Mode::Autonomous)).unwrap();
    assert!(spec.human.is_none());
    assert_eq!(
        spec.agent.unwrap().kind,
        Some(v1::agent_spec::Kind::ModelVersion("pretrain".into())),
        "the agent alone is the human-blind Stage I policy"
    );
}

#[test]
fn a_named_agent_and_human_are_the_ones_asked_for() {
    let mut r = req(Mode::Simulated);
    r.human = Some("Least_Noisy".into());
    r.agent = Some(" shared:2 ".into());
    let (spec, _, _) = spec_of(&r).unwrap();
    assert_eq!(
        spec.human.unwrap().kind,
        Some(v1::human_spec::Kind::Preset(
            v1::HumanPreset::LeastNoisy as i32
        ))
    );
    assert_eq!(
        spec.agent.unwrap().kind,
        Some(v1::agent_spec::Kind::ModelVersion("shared:2".into()))
    );
    let mut r = req(Mode::Autonomous);
    r.agent = Some("planner".into());
    assert_eq!(
        spec_of(&r).unwrap().0.agent.unwrap().kind,
        Some(v1::agent_spec::Kind::Planner(true))
    );
    let mut r = req(Mode::Shared);
    r.agent = Some("none".into());
    assert!(spec_of(&r).unwrap_err().message.contains("needs an agent"));
}

#[test]
fn realtime_trials_get_a_timeout_beyond_the_tick() {
    let mut r = req(Mode::Shared);
    r.timing = Some(Timing::Realtime { tick_ms: 300 });
    let (spec, _, _) = spec_of(&r).unwrap();
    assert_eq!(spec.human_timeout, Some(duration_from_millis(2300)));
    r.timing = Some(Timing::Realtime { tick_ms: 10 });
    assert_eq!(spec_of(&r).unwrap_err().status, StatusCode::BAD_REQUEST);
}

#[test]
fn bad_requests_say_what_is_wrong() {
    let mut r = req(Mode::Manual);
    r.operator = "  ".into();
    assert!(spec_of(&r).unwrap_err().message.contains("operator name"));
    let mut r = req(Mode::Simulated);
    r.human = Some("wizard".into());
    assert!(spec_of(&r).unwrap_err().message.contains("wizard"));
    let mut r = req(Mode::Manual);
    r.agent = Some("latest".into());
    assert!(spec_of(&r).unwrap_err().message.contains("no agent"));
    assert!(serde_json::from_value::<StartTrial>(serde_json::json!({"mode": "fly"})).is_err());
    let mut r = req(Mode::Shared);
    r.fallback = Some("pray".into());
    assert!(spec_of(&r).unwrap_err().message.contains("pray"));
}

#[test]
fn the_fallback_is_passed_by_name() {
    let mut r = req(Mode::Shared);
    assert_eq!(
        spec_of(&r).unwrap().0.fallback,
        v1::Fallback::Unspecified as i32
    );
    r.fallback = Some("planner".into());
    assert_eq!(
        spec_of(&r).unwrap().0.fallback,
        v1::Fallback::Planner as i32
    );
}
