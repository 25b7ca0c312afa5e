//! The session loop over a pair of channels instead of a browser: what it
//! answers before any trial is involved (no orchestrator is reachable).

use std::pin::Pin;
use std::task::{Context, Poll};

use axum::extract::ws::Message;
use futures_util::{Sink, Stream};
use serde_json::{Value, json};
use tandem_serving::auth::{Bearer, authed};
use tokio::sync::mpsc::{UnboundedReceiver, UnboundedSender, unbounded_channel};
use tonic::transport::Endpoint;

use super::run;
use crate::Gateway;

/// The session's end of the pair: what the page sends, where its answers go.
struct Pipe {
    from_page: UnboundedReceiver<Message>,
    to_page: UnboundedSender<Message>,
}

impl Stream for Pipe {
    type Item = Result<Message, axum::Error>;
    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        self.from_page.poll_recv(cx).map(|m| m.map(Ok))
    }
}

impl Sink<Message> for Pipe {
    type Error = axum::Error;
    fn poll_ready(self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        Poll::Ready(Ok(()))
    }
    fn start_send(self: Pin<&mut Self>, item: Message) -> Result<(), Self::Error> {
        self.to_page
            .send(item)
            .map_err(|_| axum::Error::new("the page is gone"))
    }
    fn poll_flush(self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        Poll::Ready(Ok(()))
    }
    fn poll_close(self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        Poll::Ready(Ok(()))
    }
}

/// The page's end.
struct Page {
    to_session: UnboundedSender<Message>,
    from_session: UnboundedReceiver<Message>,
}

impl Page {
    fn say(&self, text: &str) {
        self.to_session.send(Message::Text(text.into())).unwrap();
    }

    async fn hear(&mut self) -> Value {
        match self.from_session.recv().await {
            Some(Message::Text(t)) => serde_json::from_str(t.as_str()).unwrap(),
            other => panic!("expected a text frame, got {other:?}"),
        }
    }
}

fn session() -> (Page, tokio::task::JoinHandle<()>) {
    // Nothing listens there: the tests never get as far as a trial.
    let nowhere = Endpoint::from_static("http://127.0.0.1:9").connect_lazy();
    session_of(Gateway::new(authed(nowhere, Bearer::default()), None))
}

/// A session of `gw` and the page at its other end.
fn session_of(gw: Gateway) -> (Page, tokio::task::JoinHandle<()>) {
    let (to_session, from_page) = unbounded_channel();
    let (to_page, from_session) = unbounded_channel();
    let task = tokio::spawn(run(gw, Pipe { from_page, to_page }, None, None));
    (
        Page {
            to_session,
            from_session,
        },
        task,
    )
}

#[tokio::test]
async fn a_ping_is_answered_and_bad_frames_get_an_error_without_ending_the_session() {
    let (mut page, task) = session();
    page.say(r#"{"v":1,"type":"ping"}"#);
    assert_eq!(page.hear().await["type"], "pong");
    page.say("not json");
    let e = page.hear().await;
    assert_eq!(
        (e["type"].clone(), e["code"].clone()),
        (json!("error"), json!("bad_message"))
    );
    page.to_session
        .send(Message::Binary(vec![1, 2].into()))
        .unwrap();
    assert_eq!(page.hear().await["code"], "bad_message");
    // An action before joining a trial is out of order; the socket stays.
    page.say(r#"{"v":1,"type":"action","step":0,"action":1}"#);
    assert_eq!(page.hear().await["code"], "out_of_order");
    page.say(r#"{"v":1,"type":"ping"}"#);
    assert_eq!(page.hear().await["type"], "pong");
    // The page going away ends the session.
    drop(page);
    task.await.unwrap();
}

#[tokio::test]
async fn a_join_with_a_token_nobody_issued_is_refused() {
    let (mut page, task) = session();
    page.say(r#"{"v":1,"type":"join","trial":"t1","token":"forged"}"#);
    let e = page.hear().await;
    assert_eq!(e["code"], "not_your_trial", "{e}");
    page.to_session.send(Message::Close(None)).unwrap();
    task.await.unwrap();
}

#[tokio::test]
async fn a_flooding_page_is_answered_rate_limited_and_keeps_its_session() {
    let (mut page, task) = session();
    let flood = 2000;
    for _ in 0..flood {
        page.say(r#"{"v":1,"type":"ping"}"#);
    }
    let (mut pongs, mut limited) = (0, 0);
    for _ in 0..flood {
        let answer = page.hear().await;
        match (answer["type"].as_str(), answer["code"].as_str()) {
            (Some("pong"), _) => pongs += 1,
            (Some("error"), Some("rate_limited")) => limited += 1,
            other => panic!("unexpected {other:?}"),
        }
    }
    // The burst is answered; past it, the budget refills at 200 a second,
    // far slower than this page sends.
    assert!(
        pongs >= 400 && limited > 0,
        "{pongs} pongs, {limited} limited"
    );
    assert!(pongs < flood, "{pongs} pongs");
    drop(page);
    task.await.unwrap();
}

/// An operator's page playing one step of a trial on a stand-in
/// orchestrator: the gateway joins with the operator's name, shows the
/// observation, sends the page's action for that step once (a second one is
/// the gateway's refusal, never the orchestrator's), and passes the end on.
#[tokio::test]
async fn an_operators_step_goes_through_its_join_trial_stream_once() {
    // A session that stops answering fails the test instead of hanging it.
    tokio::time::timeout(
        std::time::Duration::from_secs(60),
        one_step_through_a_stand_in(),
    )
    .await
    .expect("the session answers within a minute");
}

async fn one_step_through_a_stand_in() {
    use tandem_proto::v1;
    use tandem_proto::v1::join_trial_request::Kind as Sent;
    use tandem_proto::v1::join_trial_response::Kind as Frame;

    use crate::fake::{Fake, answer};
    use crate::protocol::Timing;

    let (fake, channel) = Fake::start().await;
    let gw = Gateway::new(channel, None);
    let trial = fake.insert(v1::TrialSpec {
        human: Some(v1::HumanSpec {
            kind: Some(v1::human_spec::Kind::Client(v1::ClientHuman {
                name: "ada".into(),
            })),
        }),
        ..v1::TrialSpec::default()
    });
    let token = gw
        .claims()
        .grant(&trial.id, "ada", Timing::Lockstep)
        .unwrap();
    let (mut page, task) = session_of(gw);
    page.say(&json!({"v": 1, "type": "join", "trial": trial.id, "token": token}).to_string());
    let mut joined = fake.next_join().await;
    let first = joined.frames.message().await.unwrap().unwrap();
    let Some(Sent::Join(join)) = first.kind else {
        panic!("the first frame is the join: {first:?}")
    };
    assert_eq!(
        (join.trial_id.as_str(), join.name.as_str()),
        (trial.id.as_str(), "ada")
    );
    let welcome = page.hear().await;
    assert_eq!(
        (welcome["type"].as_str(), welcome["role"].as_str()),
        (Some("welcome"), Some("operator")),
        "{welcome}"
    );
    let observation = v1::ObservationFrame {
        step: 0,
        agent_action: v1::Action::Front as i32,
        ..v1::ObservationFrame::default()
    };
    joined
        .answers
        .send(answer(Frame::Observation(observation)))
        .await
        .unwrap();
    let shown = page.hear().await;
    assert_eq!(
        (shown["type"].as_str(), shown["step"].as_u64()),
        (Some("observation"), Some(0)),
        "{shown}"
    );
    assert_eq!(shown["agent_action"], 2, "front is the page's action 2");

    page.say(r#"{"v":1,"type":"action","step":0,"action":3}"#);
    let sent = joined.frames.message().await.unwrap().unwrap();
    let Some(Sent::Action(action)) = sent.kind else {
        panic!("the page's action: {sent:?}")
    };
    assert_eq!((action.step, action.action()), (0, v1::Action::Back));
    page.say(r#"{"v":1,"type":"action","step":0,"action":1}"#);
    assert_eq!(page.hear().await["code"], "already_acted");

    let ended = v1::Trial {
        state: v1::TrialState::Ended as i32,
        outcome: v1::TrialOutcome::Goal as i32,
        ..trial.clone()
    };
    joined
        .answers
        .send(answer(Frame::Ended(ended)))
        .await
        .unwrap();
    let end = page.hear().await;
    assert_eq!(
        (end["type"].as_str(), end["trial"]["outcome"].as_str()),
        (Some("ended"), Some("goal")),
        "{end}"
    );
    // Nothing more reached the orchestrator than the join and one action.
    drop(page);
    task.await.unwrap();
    assert!(
        joined.frames.message().await.map_or(true, |f| f.is_none()),
        "the gateway's stream ends with the session"
    );
}
