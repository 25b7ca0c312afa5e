//! Unit tests of `api`.

use tandem_wire::duration_from_millis;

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

/// The lobby's JSON API against a stand-in orchestrator: what the gateway
/// asks of it, and what it makes of the answers.
mod against_an_orchestrator {
    use axum::body::Body;
    use axum::http::header::{CONTENT_TYPE, HOST, ORIGIN};
    use axum::http::{Request, StatusCode};
    use http_body_util::BodyExt;
    use serde_json::Value;
    use tower::ServiceExt;

    use crate::Gateway;
    use crate::fake::Fake;
    use tandem_proto::v1;

    /// One request from a page on the gateway's own origin: its status and
    /// JSON body.
    async fn call(gw: &Gateway, method: &str, path: &str, body: &str) -> (StatusCode, Value) {
        let request = Request::builder()
            .method(method)
            .uri(path)
            .header(HOST, "127.0.0.1:8080")
            .header(ORIGIN, "http://127.0.0.1:8080")
            .header(CONTENT_TYPE, "application/json")
            .body(Body::from(body.to_owned()))
            .unwrap();
        // A call that hangs fails the test instead of stalling it.
        let response = tokio::time::timeout(
            std::time::Duration::from_secs(60),
            gw.router().oneshot(request),
        )
        .await
        .expect("the gateway answers within a minute")
        .unwrap();
        let status = response.status();
        let bytes = response.into_body().collect().await.unwrap().to_bytes();
        let json = serde_json::from_slice(&bytes).unwrap_or(Value::Null);
        (status, json)
    }

    #[tokio::test]
    async fn a_lobby_trial_is_started_as_its_spec_and_answered_as_its_view_with_a_claim() {
        let (fake, channel) = Fake::start().await;
        let gw = Gateway::new(channel, None);
        let body = r#"{"mode": "shared", "operator": "ada", "agent": "planner", "c2": 5}"#;
        let (status, started) = call(&gw, "POST", "/api/v1/trials", body).await;
        assert_eq!(status, StatusCode::CREATED, "{started}");
        // What the orchestrator was asked: one trial, ada's, with the planner.
        let specs = fake.started();
        assert_eq!(specs.len(), 1);
        let spec = &specs[0];
        assert_eq!(
            spec.human.as_ref().and_then(|h| h.kind.clone()),
            Some(v1::human_spec::Kind::Client(v1::ClientHuman {
                name: "ada".into()
            }))
        );
        assert_eq!(
            spec.agent.as_ref().and_then(|a| a.kind.clone()),
            Some(v1::agent_spec::Kind::Planner(true))
        );
        assert_eq!(spec.assist.map(|a| a.c2), Some(5.0));
        // What the page gets: the orchestrator's trial as the page sees it,
        // and the token to play it with.
        let trial = &started["trial"];
        assert_eq!(trial["id"], "fake-1");
        assert_eq!(
            (trial["mode"].as_str(), trial["state"].as_str()),
            (Some("shared"), Some("waiting"))
        );
        assert_eq!(trial["operator"], "ada");
        assert_eq!(trial["agent"], "planner");
        assert!(
            started["token"].as_str().is_some_and(|t| t.len() == 32),
            "{started}"
        );
        // Read back through the gateway: the same trial.
        let (status, read) = call(&gw, "GET", "/api/v1/trials/fake-1", "").await;
        assert_eq!(status, StatusCode::OK, "{read}");
        assert_eq!(read["id"], "fake-1");
        assert_eq!(read["assist"]["c2"], 5.0);
    }

    #[tokio::test]
    async fn the_orchestrators_refusals_are_the_pages_errors_with_their_reasons() {
        let (fake, channel) = Fake::start().await;
        let gw = Gateway::new(channel, None);
        fake.refuse_next_start(tonic::Status::invalid_argument(
            "layout: 40 trees in one cell",
        ));
        let body = r#"{"mode": "simulated", "human": "random"}"#;
        let (status, refused) = call(&gw, "POST", "/api/v1/trials", body).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{refused}");
        let message = refused["error"]["message"].as_str().unwrap_or_default();
        assert!(message.contains("40 trees in one cell"), "{refused}");
        let (status, missing) = call(&gw, "GET", "/api/v1/trials/fake-9", "").await;
        assert_eq!(status, StatusCode::NOT_FOUND, "{missing}");
        // A refusal of the gateway's own never reaches the orchestrator.
        let before = fake.started().len();
        let (status, _) = call(&gw, "POST", "/api/v1/trials", r#"{"mode": "shared"}"#).await;
        assert_eq!(
            status,
            StatusCode::BAD_REQUEST,
            "a shared trial needs its operator"
        );
        assert_eq!(fake.started().len(), before);
    }
}
