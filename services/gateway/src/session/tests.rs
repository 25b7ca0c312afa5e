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
    let (to_session, from_page) = unbounded_channel();
    let (to_page, from_session) = unbounded_channel();
    // Nothing listens there: the tests never get as far as a trial.
    let nowhere = Endpoint::from_static("http://127.0.0.1:9").connect_lazy();
    let gw = Gateway::new(authed(nowhere, Bearer::default()), None);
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
