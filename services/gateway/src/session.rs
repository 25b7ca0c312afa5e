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
mod orchestrator;
mod play;
mod socket;
mod watching;

use axum::Extension;
use axum::extract::State;
use axum::extract::ws::{Message, WebSocketUpgrade};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use futures_util::{Sink, SinkExt, Stream};
use tandem_proto::v1;
use tandem_serving::auth::{Caller, Role};

use crate::Gateway;
use crate::error::ApiError;
use crate::login::{ParticipantPage, may_act};
use crate::protocol::{ClientMessage, ErrorCode, MAX_FRAME, ProtocolError, ServerMessage};

use metered::Metered;
use play::play;
use socket::{Exit, Received, receive, send};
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
    let permit = match gw.session_permit() {
        Ok(permit) => permit,
        Err(max) => {
            metrics::counter!("tandem_websocket_refused_total").increment(1);
            return ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                format!("the gateway has its {max} sessions open; try again later"),
            )
            .into_response();
        }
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
    let stop = gw.stopping();
    loop {
        let received = tokio::select! {
            () = stop.cancelled() => break,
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
                    Ok(claim) => play(&gw, &mut socket, &trial, claim, &stop).await,
                    Err(e) => Err(ProtocolError::new(ErrorCode::NotYourTrial, e.to_string())),
                }
            }
            Received::Message(ClientMessage::Watch { trial }) => {
                match may_watch(&gw, caller.as_ref(), participant.as_ref(), &trial).await {
                    Ok(()) => watch_trial(&gw, &mut socket, &trial, &stop).await,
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

#[cfg(test)]
mod tests;
