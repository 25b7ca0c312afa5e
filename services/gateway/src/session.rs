//! One browser WebSocket: a play session (the operator's `JoinTrial`
//! stream) or a watch session (a `WatchTrial` stream).
//!
//! The session validates every message before it reaches the orchestrator:
//! an action must be for the step the latest observation announced and at
//! most one per step (a held key's auto-repeat, or a double click, is
//! answered `already_acted` and goes no further). In real-time trials the
//! session itself sends, every `tick_ms`, the arrow the page says is held.
//! Dropping the socket ends the `JoinTrial` stream, which frees the human
//! slot: the operator's page can join again while the trial waits (within
//! its human timeout). A join with the operator's token while an older
//! session still holds the slot (a second tab, a dropped network not yet
//! noticed) takes it over: the old session is told `replaced` and ends.

mod metered;
mod play;
mod watching;

use std::sync::Arc;

use axum::Extension;
use axum::extract::State;
use axum::extract::ws::{Message, WebSocketUpgrade};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use futures_util::{Sink, SinkExt, Stream, StreamExt};
use tandem_proto::v1;
use tandem_serving::auth::{AuthChannel, Caller, Role};
use tonic::Code;

use crate::Gateway;
use crate::error::ApiError;
use crate::login::{ParticipantPage, may_act};
use crate::protocol::{
    AssistView, ClientMessage, ErrorCode, MAX_FRAME, ProtocolError, ServerMessage, parse,
};
use crate::view::Board;

use metered::{MESSAGE_BURST, MESSAGES_PER_SECOND, Metered};
use play::play;
use watching::watch_trial;

/// `GET /api/v1/ws`.
/// Beyond the gateway's session limit the upgrade is refused with 503.
pub async fn upgrade(
    State(gw): State<Gateway>,
    caller: Option<Extension<Caller>>,
    participant: Option<Extension<ParticipantPage>>,
    ws: WebSocketUpgrade,
) -> Response {
    let caller = caller.map(|Extension(c)| c);
    let participant = participant.map(|Extension(p)| p);
    let Ok(permit) = Arc::clone(&gw.inner.sessions).try_acquire_owned() else {
        let max = gw.inner.max_sessions;
        metrics::counter!("tandem_websocket_refused_total").increment(1);
        return ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            format!("the gateway has its {max} sessions open; try again later"),
        )
        .into_response();
    };
    ws.max_message_size(MAX_FRAME)
        .on_upgrade(move |socket| async move {
            metrics::gauge!("tandem_websocket_sessions").increment(1.0);
            metrics::counter!("tandem_websocket_sessions_total").increment(1);
            run(gw, socket, caller, participant).await;
            metrics::gauge!("tandem_websocket_sessions").decrement(1.0);
            drop(permit);
        })
}

/// What a session talks over: axum's WebSocket, or anything with its two
/// halves (the unit tests use a pair of channels), with its page's budget
/// of messages ([`Metered`]).
pub trait Socket:
    Stream<Item = Result<Message, axum::Error>> + Sink<Message> + Unpin + Send
{
    /// Spends one message of the page's budget; false when it is spent.
    fn admit(&mut self) -> bool;
}

impl<T> Socket for Metered<T>
where
    T: Stream<Item = Result<Message, axum::Error>> + Sink<Message> + Unpin + Send,
{
    fn admit(&mut self) -> bool {
        Metered::admit(self)
    }
}

/// Why a session loop returned.
enum Exit {
    /// The browser went away (or the gateway stops): close.
    Closed,
    /// The trial ended (or its stream did): close after the last message.
    Done,
}

/// An operator logged in to the web UI watches only its own trials; with
/// logins, a page without one only its participant's.
async fn may_watch(
    gw: &Gateway,
    caller: Option<&Caller>,
    participant: Option<&ParticipantPage>,
    trial: &str,
) -> Result<(), ProtocolError> {
    if let (None, Some(ParticipantPage(code))) = (caller, participant) {
        if crate::study::participant::owns(gw, code, trial).await {
            return Ok(());
        }
        return Err(ProtocolError::new(
            ErrorCode::NotYourTrial,
            "a participant's page watches only the participant's own trials",
        ));
    }
    let Some(caller) = caller.filter(|c| c.role == Role::Operator) else {
        return Ok(());
    };
    let found = gw
        .orchestrator()
        .get_trial(v1::GetTrialRequest {
            id: trial.to_owned(),
        })
        .await
        .map_err(|s| ProtocolError::new(ErrorCode::NotFound, s.message().to_owned()))?
        .into_inner();
    may_act(Some(caller), &gw.view(&found).operator, "watch")
        .map_err(|e| ProtocolError::new(ErrorCode::NotYourTrial, e.message))
}

/// What one received WebSocket message is.
enum Received {
    Message(ClientMessage),
    Refused(ProtocolError),
    Gone,
    Nothing,
}

async fn receive(socket: &mut impl Socket) -> Received {
    match socket.next().await {
        None | Some(Err(_)) | Some(Ok(Message::Close(_))) => Received::Gone,
        Some(Ok(Message::Text(_) | Message::Binary(_))) if !socket.admit() => {
            Received::Refused(ProtocolError::new(
                ErrorCode::RateLimited,
                format!(
                    "more than {MESSAGES_PER_SECOND} messages a second (bursts of {MESSAGE_BURST}); this one was dropped"
                ),
            ))
        }
        Some(Ok(Message::Text(text))) => match parse(text.as_str()) {
            Ok(m) => Received::Message(m),
            Err(e) => Received::Refused(e),
        },
        Some(Ok(Message::Binary(_))) => Received::Refused(ProtocolError::new(
            ErrorCode::BadMessage,
            "messages are JSON text frames",
        )),
        Some(Ok(Message::Ping(_) | Message::Pong(_))) => Received::Nothing,
    }
}

/// Sends one message; false when the browser is gone.
async fn send(socket: &mut impl Socket, message: &ServerMessage) -> bool {
    socket
        .send(Message::Text(message.to_text().into()))
        .await
        .is_ok()
}

/// Serves one socket until the page goes or the gateway stops.
async fn run<T>(
    gw: Gateway,
    socket: T,
    caller: Option<Caller>,
    participant: Option<ParticipantPage>,
) where
    T: Stream<Item = Result<Message, axum::Error>> + Sink<Message> + Unpin + Send,
{
    let mut socket = Metered::new(socket);
    let mut stop = gw.stopping();
    loop {
        let received = tokio::select! {
            _ = stop.changed() => break,
            r = receive(&mut socket) => r,
        };
        let result = match received {
            Received::Gone => return,
            Received::Nothing => continue,
            Received::Refused(e) => Err(e),
            Received::Message(ClientMessage::Ping) => {
                if send(&mut socket, &ServerMessage::Pong).await {
                    continue;
                }
                return;
            }
            Received::Message(ClientMessage::Join { trial, token }) => {
                match gw.claims().check(&trial, &token) {
                    Ok(claim) => play(&gw, &mut socket, &trial, claim, &mut stop).await,
                    Err(e) => Err(ProtocolError::new(ErrorCode::NotYourTrial, e.to_string())),
                }
            }
            Received::Message(ClientMessage::Watch { trial }) => {
                match may_watch(&gw, caller.as_ref(), participant.as_ref(), &trial).await {
                    Ok(()) => watch_trial(&gw, &mut socket, &trial, &mut stop).await,
                    Err(e) => Err(e),
                }
            }
            Received::Message(_) => Err(ProtocolError::new(
                ErrorCode::OutOfOrder,
                "join a trial (or watch one) first",
            )),
        };
        match result {
            Ok(Exit::Closed) => return,
            Ok(Exit::Done) => break,
            // A join or watch that could not start: say why; the page may
            // try again on the same socket.
            Err(e) => {
                if !send(&mut socket, &e.into()).await {
                    return;
                }
            }
        }
    }
    let _ = socket.send(Message::Close(None)).await;
}

fn from_status(s: &tonic::Status) -> ProtocolError {
    let code = match s.code() {
        Code::NotFound => ErrorCode::NotFound,
        Code::AlreadyExists => ErrorCode::Occupied,
        Code::FailedPrecondition => ErrorCode::NotAllowed,
        Code::InvalidArgument => ErrorCode::BadMessage,
        _ => ErrorCode::Unavailable,
    };
    ProtocolError::new(code, s.message().to_owned())
}

/// An error frame of the orchestrator, as the page's error.
fn from_frame(e: &v1::ErrorFrame) -> ProtocolError {
    let code = match Code::from_i32(e.code) {
        Code::FailedPrecondition if e.message.starts_with("action for step") => {
            ErrorCode::WrongStep
        }
        Code::FailedPrecondition => ErrorCode::NotAllowed,
        Code::InvalidArgument if e.message.starts_with("assist") => ErrorCode::InvalidSettings,
        Code::InvalidArgument => ErrorCode::BadAction,
        _ => ErrorCode::Unavailable,
    };
    ProtocolError::new(code, e.message.clone())
}

fn assist_view(a: &v1::AssistSettings, adjustable: bool) -> AssistView {
    AssistView {
        c1: a.c1,
        c2: a.c2,
        override_enabled: a.override_enabled,
        override_probability: a.override_probability,
        adjustable,
    }
}

/// The wire action of a page action index (-1 none, 0..=3).
fn wire_action(index: i8) -> Result<v1::Action, ProtocolError> {
    tandem_proto::action_from_index(i64::from(index)).map_err(|other| {
        ProtocolError::new(
            ErrorCode::BadAction,
            format!("action {other} is not one (0 left, 1 right, 2 front, 3 back, -1 none)"),
        )
    })
}

/// A trial and its board at the start.
async fn load(
    orchestrator: &mut v1::orchestrator_client::OrchestratorClient<AuthChannel>,
    trial_id: &str,
) -> Result<(v1::Trial, Board), ProtocolError> {
    let trial = orchestrator
        .get_trial(v1::GetTrialRequest {
            id: trial_id.to_owned(),
        })
        .await
        .map_err(|s| from_status(&s))?
        .into_inner();
    let board = Board::new(&trial)
        .map_err(|e| ProtocolError::new(ErrorCode::Unavailable, e.to_string()))?;
    Ok((trial, board))
}

#[cfg(test)]
mod tests;
