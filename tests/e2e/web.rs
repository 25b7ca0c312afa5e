//! The gateway's JSON API and WebSocket protocol (web/PROTOCOL.md), spoken
//! to a real `tandem up` without a browser: every message type, the bad
//! ones, operators kept out of each other's trials, a rejoin after a drop,
//! real-time stepping, and the steps landing in the datastore.

use std::time::Duration;

use bytes::Bytes;
use futures_util::{SinkExt, StreamExt};
use http_body_util::{BodyExt, Full};
use hyper_util::client::legacy::Client;
use hyper_util::rt::TokioExecutor;
use serde_json::{Value, json};
use tandem_proto::v1;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};
use tonic::transport::Channel;

use crate::support::{InProcess, e2e, eventually, samples, with_platform};

/// One HTTP request; the status and the body (JSON, or a string).
pub async fn http(addr: &str, method: &str, path: &str, body: Option<Value>) -> (u16, Value) {
    http_with(addr, method, path, &[], body).await
}

/// One HTTP request with extra `headers`.
async fn http_with(
    addr: &str,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: Option<Value>,
) -> (u16, Value) {
    let (status, _, body) = http_full(addr, method, path, headers, body).await;
    (status, body)
}

/// One HTTP request with extra `headers`; the status, the response's
/// headers and the body (JSON, or a string).
pub async fn http_full(
    addr: &str,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: Option<Value>,
) -> (u16, http::HeaderMap, Value) {
    let client = Client::builder(TokioExecutor::new()).build_http::<Full<Bytes>>();
    let mut req = http::Request::builder()
        .method(method)
        .uri(format!("http://{addr}{path}"));
    for (name, value) in headers {
        req = req.header(*name, *value);
    }
    if body.is_some() {
        req = req.header("content-type", "application/json");
    }
    let payload = body.map_or_else(Bytes::new, |b| Bytes::from(b.to_string()));
    let res = client
        .request(req.body(Full::new(payload)).unwrap())
        .await
        .expect("the gateway answers");
    let status = res.status().as_u16();
    let headers = res.headers().clone();
    let bytes = res.into_body().collect().await.unwrap().to_bytes();
    let text = String::from_utf8_lossy(&bytes).into_owned();
    (
        status,
        headers,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

/// Starts a trial through the lobby's API; the answer's `trial` and `token`.
pub async fn start(addr: &str, body: Value) -> (Value, Option<String>) {
    let (status, started) = http(addr, "POST", "/api/v1/trials", Some(body)).await;
    assert_eq!(status, 201, "{started}");
    let token = started["token"].as_str().map(str::to_owned);
    (started["trial"].clone(), token)
}

pub type Socket = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// Asks the gateway for trial `id`'s human slot for `operator`.
async fn claim(web: &str, id: &str, operator: &str) -> (u16, Value) {
    let path = format!("/api/v1/trials/{id}/claim");
    http(web, "POST", &path, Some(json!({"operator": operator}))).await
}

/// Asks the gateway to stop trial `id` with an operator's `token`.
async fn stop(web: &str, id: &str, token: &str) -> (u16, Value) {
    let path = format!("/api/v1/trials/{id}/stop");
    http(web, "POST", &path, Some(json!({"token": token}))).await
}

pub async fn socket(addr: &str) -> Socket {
    let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/v1/ws"))
        .await
        .expect("the WebSocket opens");
    ws
}

/// A WebSocket handshake with extra `headers`: the socket, or the HTTP
/// status that refused it.
pub async fn try_socket(addr: &str, headers: &[(&str, &str)]) -> Result<Socket, u16> {
    try_socket_with(addr, "", headers).await
}

/// [`try_socket`] with a query string (`?participant=CODE`).
pub async fn try_socket_with(
    addr: &str,
    query: &str,
    headers: &[(&str, &str)],
) -> Result<Socket, u16> {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    let mut request = format!("ws://{addr}/api/v1/ws{query}")
        .into_client_request()
        .unwrap();
    for (name, value) in headers {
        request.headers_mut().insert(
            http::HeaderName::from_bytes(name.as_bytes()).unwrap(),
            http::HeaderValue::from_str(value).unwrap(),
        );
    }
    match tokio_tungstenite::connect_async(request).await {
        Ok((ws, _)) => Ok(ws),
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => {
            Err(response.status().as_u16())
        }
        Err(e) => panic!("the handshake failed without an answer: {e}"),
    }
}

pub async fn say(ws: &mut Socket, message: Value) {
    ws.send(Message::text(message.to_string())).await.unwrap();
}

/// Sends an `action` message.
pub async fn act(ws: &mut Socket, step: u32, action: i64) {
    say(
        ws,
        json!({"v": 1, "type": "action", "step": step, "action": action}),
    )
    .await;
}

/// Sends a `join` message.
pub async fn join(ws: &mut Socket, trial: &str, token: &str) {
    say(
        ws,
        json!({"v": 1, "type": "join", "trial": trial, "token": token}),
    )
    .await;
}

async fn say_raw(ws: &mut Socket, text: &str) {
    ws.send(Message::text(text.to_owned())).await.unwrap();
}

/// The next protocol message (skipping WebSocket pings); checks `v`.
pub async fn hear(ws: &mut Socket) -> Value {
    loop {
        let msg = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .expect("a message within 10 s")
            .expect("the socket is open")
            .unwrap();
        if let Message::Text(t) = msg {
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            assert_eq!(v["v"], 1, "{v}");
            return v;
        }
    }
}

pub async fn hear_type(ws: &mut Socket, kind: &str) -> Value {
    let m = hear(ws).await;
    assert_eq!(m["type"], kind, "{m}");
    m
}

async fn expect_error(ws: &mut Socket, code: &str) {
    let m = hear_type(ws, "error").await;
    assert_eq!(m["code"], code, "{m}");
    assert!(!m["message"].as_str().unwrap().is_empty());
}

/// Waits until the datastore holds `n` steps of trial `id` (writes are
/// batched off the step path).
pub async fn wait_for_samples(channel: &Channel, id: &str, n: usize) -> Vec<v1::Step> {
    eventually(format!("trial {id} recorded with {n} steps"), || async {
        let steps = samples(channel, id, false).await;
        (steps.len() >= n).then_some(steps)
    })
    .await
}

#[test]
fn an_operator_plays_through_the_websocket_and_bad_messages_are_answered() {
    with_platform(|p| async move {
        let web = p.web.clone();
        let (trial, token) = start(
            &web,
            json!({"mode": "manual", "operator": "ada", "seed": 5, "human_timeout_ms": 0}),
        )
        .await;
        let id = trial["id"].as_str().unwrap().to_owned();
        let token = token.expect("a manual trial comes with the operator's token");
        assert_eq!(trial["mode"], "manual");
        assert_eq!(trial["operator"], "ada");

        let mut ws = socket(&web).await;
        say_raw(&mut ws, "this is not json").await;
        expect_error(&mut ws, "bad_message").await;
        say(&mut ws, json!({"v": 2, "type": "ping"})).await;
        expect_error(&mut ws, "unsupported_version").await;
        act(&mut ws, 0, 0).await;
        expect_error(&mut ws, "out_of_order").await;
        join(&mut ws, &id, "guess").await;
        expect_error(&mut ws, "not_your_trial").await;
        ws.send(Message::binary(vec![1u8, 2, 3])).await.unwrap();
        expect_error(&mut ws, "bad_message").await;
        // Over PROTOCOL.md's 4 KiB: answered, and the session goes on.
        let long = format!(
            r#"{{"v": 1, "type": "ping", "pad": "{}"}}"#,
            "x".repeat(5000)
        );
        say_raw(&mut ws, &long).await;
        expect_error(&mut ws, "bad_message").await;
        say(&mut ws, json!({"v": 1, "type": "ping"})).await;
        hear_type(&mut ws, "pong").await;

        join(&mut ws, &id, &token).await;
        let welcome = hear_type(&mut ws, "welcome").await;
        assert_eq!(welcome["role"], "operator");
        assert_eq!(welcome["timing"]["mode"], "lockstep");
        assert_eq!(
            (
                welcome["frame"]["sector"].as_u64(),
                welcome["frame"]["ring"].as_u64()
            ),
            (Some(0), Some(0))
        );
        assert_eq!(welcome["frame"]["cells"][0], "storage");
        let obs = hear_type(&mut ws, "observation").await;
        assert_eq!(obs["step"], 0);
        assert!(obs["timeout_ms"].is_null(), "lockstep waits: {obs}");

        act(&mut ws, 3, 0).await;
        expect_error(&mut ws, "wrong_step").await;
        act(&mut ws, 0, 9).await;
        expect_error(&mut ws, "bad_action").await;
        say(&mut ws, json!({"v": 1, "type": "hold", "action": 0})).await;
        expect_error(&mut ws, "out_of_order").await;
        say(&mut ws, json!({"v": 1, "type": "assist", "c1": 1, "c2": 1, "override_enabled": false, "override_probability": 0})).await;
        expect_error(&mut ws, "not_allowed").await;
        // Left from the storage cell always moves to sector 1 (ring 0 is never
        // shadowed and an empty head takes any trees there).
        act(&mut ws, 0, 0).await;
        // A repeated key for the same step goes no further.
        act(&mut ws, 0, 0).await;
        let mut saw_step = None;
        let (mut saw_repeat, mut saw_next) = (false, false);
        // The step, the refusal of the repeat and the next observation, in
        // whatever order they cross.
        while saw_step.is_none() || !saw_repeat || !saw_next {
            let m = hear(&mut ws).await;
            match m["type"].as_str().unwrap() {
                "step" => saw_step = Some(m),
                "error" => {
                    assert_eq!(m["code"], "already_acted", "{m}");
                    saw_repeat = true;
                }
                "observation" => {
                    assert_eq!(m["step"], 1);
                    saw_next = true;
                }
                other => panic!("unexpected {other}: {m}"),
            }
        }
        let step = saw_step.unwrap();
        assert_eq!(step["human_action"], 0);
        assert_eq!(step["executed_action"], 0);
        assert!(step["event"] == "move" || step["event"] == "cut", "{step}");
        assert_eq!(step["frame"]["sector"], 1);
        assert_eq!(step["frame"]["ring"], 0);

        // The same operator's page again (a reload, or a drop the gateway has
        // not noticed): it takes the human slot over at the waiting step, and
        // the old session is told and closed.
        let mut second = socket(&web).await;
        join(&mut second, &id, &token).await;
        let welcome = hear_type(&mut second, "welcome").await;
        assert_eq!(welcome["trial"]["steps"], 1);
        let obs = hear_type(&mut second, "observation").await;
        assert_eq!(obs["step"], 1);
        assert_eq!(obs["frame"]["sector"], 1);
        expect_error(&mut ws, "replaced").await;
        let closed = tokio::time::timeout(Duration::from_secs(5), async {
            loop {
                match ws.next().await {
                    None | Some(Err(_)) | Some(Ok(Message::Close(_))) => break,
                    Some(Ok(_)) => {}
                }
            }
        })
        .await;
        assert!(closed.is_ok(), "the replaced session closes");

        // Anyone may watch; a watcher cannot act.
        let mut watcher = socket(&web).await;
        say(&mut watcher, json!({"v": 1, "type": "watch", "trial": id})).await;
        let w = hear_type(&mut watcher, "welcome").await;
        assert_eq!(w["role"], "watcher");
        let first = hear_type(&mut watcher, "step").await;
        assert_eq!(first["step"], 0);
        assert_eq!(first["frame"], step["frame"]);
        act(&mut watcher, 1, 1).await;
        expect_error(&mut watcher, "out_of_order").await;

        // Another operator's trial: ada's token does not open it.
        let (bobs, bob_token) = start(&web, json!({"mode": "manual", "operator": "bob"})).await;
        let bob_id = bobs["id"].as_str().unwrap();
        join(&mut second, bob_id, &token).await;
        expect_error(&mut second, "out_of_order").await;
        let mut third = socket(&web).await;
        join(&mut third, bob_id, &token).await;
        expect_error(&mut third, "not_your_trial").await;
        let (status, body) = stop(&web, bob_id, &token).await;
        assert_eq!(status, 403, "{body}");
        let (status, _) = stop(&web, bob_id, bob_token.as_deref().unwrap()).await;
        assert_eq!(status, 200);

        // The step is in the datastore; stopping ends the operator's session.
        let channel = p.channel.clone();
        let recorded = wait_for_samples(&channel, &id, 1).await;
        assert_eq!(recorded[0].executed_action, v1::Action::Left as i32);
        assert_eq!(recorded[0].human_action, v1::Action::Left as i32);
        let (status, stopped) = stop(&web, &id, &token).await;
        assert_eq!(status, 200, "{stopped}");
        let ended = hear_type(&mut second, "ended").await;
        assert_eq!(ended["trial"]["outcome"], "terminated");
        assert_eq!(ended["trial"]["metrics"]["steps"], 1);
    });
}

#[test]
fn a_shared_trial_shows_the_agent_and_takes_the_operators_autonomy_settings() {
    with_platform(|p| async move {
        let web = p.web.clone();
        let (trial, token) = start(
            &web,
            json!({"mode": "shared", "operator": "cy", "seed": 2, "c1": 10, "c2": 10}),
        )
        .await;
        let id = trial["id"].as_str().unwrap();
        assert_eq!(trial["assist"]["adjustable"], true);
        let mut ws = socket(&web).await;
        join(&mut ws, id, &token.unwrap()).await;
        let welcome = hear_type(&mut ws, "welcome").await;
        assert_eq!(welcome["trial"]["mode"], "shared");
        assert_eq!(welcome["trial"]["agent"], "shared:1");
        let obs = hear_type(&mut ws, "observation").await;
        assert!(
            obs["agent_action"].is_u64(),
            "the agent's choice is shown: {obs}"
        );
        assert_eq!(obs["z1"].as_array().unwrap().len(), 5);

        say(&mut ws, json!({"v": 1, "type": "assist", "c1": 10, "c2": 5, "override_enabled": true, "override_probability": 1.0})).await;
        let assist = hear_type(&mut ws, "assist").await;
        assert_eq!(
            (assist["c2"].as_f64(), assist["override_enabled"].as_bool()),
            (Some(5.0), Some(true))
        );
        say(&mut ws, json!({"v": 1, "type": "assist", "c1": 10, "c2": 5, "override_enabled": true, "override_probability": 3.0})).await;
        expect_error(&mut ws, "invalid_settings").await;
        // With override at probability 1 the operator's action is executed.
        act(&mut ws, 0, 0).await;
        let step = hear_type(&mut ws, "step").await;
        assert_eq!(step["human_action"], 0);
        assert!(step["agent_action"].is_u64(), "{step}");
        assert_eq!(step["executed_action"], 0);
        assert_eq!(step["overridden"], step["agent_action"] != 0);
        let r2 = if step["agent_action"] == 0 {
            1.0
        } else {
            step["r2"].as_f64().unwrap()
        };
        let expected = 10.0 * step["r1"].as_f64().unwrap() + 5.0 * r2;
        assert!(
            (step["reward"].as_f64().unwrap() - expected).abs() < 1e-9,
            "c2 = 5 is in force: {step}"
        );
    });
}

#[test]
fn a_real_time_trial_steps_with_the_held_arrow() {
    with_platform(|p| async move {
        let web = p.web.clone();
        let (trial, token) = start(
        &web,
        json!({"mode": "manual", "operator": "dee", "seed": 9, "timing": {"mode": "realtime", "tick_ms": 150}}),
    )
    .await;
        assert_eq!(trial["human_timeout_ms"], 2150);
        let id = trial["id"].as_str().unwrap();
        let mut ws = socket(&web).await;
        join(&mut ws, id, &token.unwrap()).await;
        let welcome = hear_type(&mut ws, "welcome").await;
        assert_eq!(
            welcome["timing"],
            json!({"mode": "realtime", "tick_ms": 150})
        );
        hear_type(&mut ws, "observation").await;
        act(&mut ws, 0, 0).await;
        expect_error(&mut ws, "out_of_order").await;
        say(&mut ws, json!({"v": 1, "type": "hold", "action": 0})).await;
        let started = std::time::Instant::now();
        let first = hear_type(&mut ws, "step").await;
        assert_eq!(
            first["human_action"], 0,
            "the held arrow is the action: {first}"
        );
        say(&mut ws, json!({"v": 1, "type": "hold", "action": null})).await;
        // The release lands before some tick; the ticks before it may still
        // carry the held arrow, every one after it none.
        let mut ticks = 1;
        let second = loop {
            hear_type(&mut ws, "observation").await;
            let step = hear_type(&mut ws, "step").await;
            ticks += 1;
            if step["human_action"].is_null() {
                break step;
            }
            assert_eq!(step["human_action"], 0, "only the held arrow: {step}");
            assert!(ticks < 20, "the release never took effect");
        };
        assert_eq!(second["event"], "idle");
        hear_type(&mut ws, "observation").await;
        let third = hear_type(&mut ws, "step").await;
        assert!(
            third["human_action"].is_null(),
            "released stays released: {third}"
        );
        // Three ticks, a full period of 150 ms apart.
        assert!(
            started.elapsed() >= Duration::from_millis(290),
            "{:?}",
            started.elapsed()
        );
    });
}

#[test]
fn the_lobby_api_serves_the_page_and_refuses_bad_requests() {
    with_platform(|p| async move {
        let web = p.web.clone();
        let (status, page) = http(&web, "GET", "/", None).await;
        assert_eq!(status, 200);
        assert!(page.as_str().unwrap().contains("<title>Tandem"), "{page}");
        let (status, js) = http(&web, "GET", "/assets/main.js", None).await;
        assert_eq!(status, 200);
        assert!(js.as_str().unwrap().contains("from \"./play.js\""), "{js}");
        // Every module main.js imports, directly or not, is served.
        let (status, play) = http(&web, "GET", "/assets/play.js", None).await;
        assert_eq!(status, 200);
        assert!(play.as_str().unwrap().contains("PROTOCOL = 1"));
        let (status, body) = http(&web, "GET", "/assets/nope.js", None).await;
        assert_eq!(status, 404, "{body}");
        let (status, body) = http(&web, "GET", "/no/such/page", None).await;
        assert_eq!(status, 404);
        assert!(body["error"]["message"].is_string());

        for (request, status, says) in [
            (json!({"mode": "fly"}), 422, "mode"),
            (json!({"mode": "manual"}), 400, "operator name"),
            (
                json!({"mode": "shared", "operator": "x", "agent": "shared:99"}),
                404,
                "shared:99",
            ),
            (
                json!({"mode": "simulated", "human": "wizard"}),
                400,
                "wizard",
            ),
            (
                json!({"mode": "shared", "operator": "x", "timing": {"mode": "realtime", "tick_ms": 5}}),
                400,
                "tick_ms",
            ),
            (
                json!({"mode": "shared", "operator": "x", "c1": 1, "override_enabled": true, "override_probability": 2}),
                400,
                "override",
            ),
        ] {
            let (got, body) = http(&web, "POST", "/api/v1/trials", Some(request.clone())).await;
            assert_eq!(got, status, "{request}: {body}");
            let message = body["error"]["message"].as_str().unwrap_or_default();
            assert!(message.contains(says), "{request}: {message}");
        }
        let (status, body) = http(&web, "GET", "/api/v1/trials/nope", None).await;
        assert_eq!(status, 404, "{body}");

        // A researcher's open client trial can be claimed once; an autonomous
        // one cannot be played.
        let channel = p.channel.clone();
        let open = crate::support::start_client_trial(&channel).await;
        let (status, claimed) = claim(&web, &open, "eve").await;
        assert_eq!(status, 200, "{claimed}");
        assert!(claimed["token"].is_string());
        let (status, _) = claim(&web, &open, "fay").await;
        assert_eq!(status, 409);
        let (auto, token) = start(
            &web,
            json!({"mode": "autonomous", "agent": "planner", "seed": 1}),
        )
        .await;
        assert!(token.is_none());
        let auto_id = auto["id"].as_str().unwrap();
        let (status, _) = claim(&web, auto_id, "eve").await;
        assert_eq!(status, 409);
        let (status, list) = http(&web, "GET", "/api/v1/trials", None).await;
        assert_eq!(status, 200);
        let listed = list["trials"].as_array().unwrap();
        assert!(
            listed
                .iter()
                .any(|t| t["id"] == open.as_str() && t["claimed"] == true)
        );
        assert!(
            listed
                .iter()
                .any(|t| t["id"] == auto_id && t["mode"] == "autonomous")
        );
        let (status, jobs) = http(&web, "GET", "/api/v1/jobs", None).await;
        assert_eq!(status, 200, "{jobs}");
        assert!(jobs["jobs"].is_array());
        let (status, body) = http(
            &web,
            "POST",
            "/api/v1/jobs",
            Some(json!({"stage": "dance"})),
        )
        .await;
        assert_eq!(status, 400, "{body}");
    });
}

/// A page of another origin cannot drive the gateway (a cross-site POST, a
/// hijacked WebSocket), a name that is not the gateway's is refused (DNS
/// rebinding), and WebSocket sessions beyond the limit get 503 until one
/// closes.
#[test]
fn foreign_origins_and_host_names_are_refused_and_sessions_are_capped() {
    e2e(async move {
        let data = tempfile::TempDir::new().unwrap();
        let mut config = tandem::AppConfig::local(data.path());
        config.web.max_sessions = 2;
        let up = InProcess::start(&config).await;
        let web = up.web().to_owned();
        let own = format!("http://{web}");
        let manual = json!({"mode": "manual", "operator": "eve"});
        let (status, _) = http_with(&web, "GET", "/api/v1/trials", &[("origin", &own)], None).await;
        assert_eq!(status, 200, "the page's own origin passes");
        for headers in [
            [("origin", "http://evil.example")],
            [("origin", "null")],
            [("host", "evil.example:8080")],
        ] {
            let (status, body) = http_with(
                &web,
                "POST",
                "/api/v1/trials",
                &headers,
                Some(manual.clone()),
            )
            .await;
            assert_eq!(status, 403, "{headers:?}: {body}");
            assert!(body["error"]["message"].is_string(), "{body}");
        }
        let listed = OrchestratorClient::new(up.channel().await)
            .list_trials(v1::ListTrialsRequest::default())
            .await
            .unwrap()
            .into_inner();
        assert!(
            listed.trials.is_empty(),
            "a refused request started a trial"
        );
        assert_eq!(
            try_socket(&web, &[("origin", "http://evil.example")])
                .await
                .err(),
            Some(403)
        );
        let first = try_socket(&web, &[("origin", &own)]).await.unwrap();
        let _second = try_socket(&web, &[]).await.unwrap();
        assert_eq!(try_socket(&web, &[]).await.err(), Some(503));
        drop(first);
        // The first session's slot frees when the gateway sees it close.
        loop {
            match try_socket(&web, &[]).await {
                Ok(_) => break,
                Err(503) => tokio::time::sleep(Duration::from_millis(20)).await,
                Err(other) => panic!("refused with {other}"),
            }
        }
        up.stop().await;
    });
}
