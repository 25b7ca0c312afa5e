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

use std::time::Duration;

use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::response::Response;
use tandem_proto::v1;
use tandem_proto::v1::join_trial_response::Kind as Frame;
use tokio::sync::{mpsc, watch};
use tokio::time::Instant;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Code;
use tonic::transport::Channel;

use crate::Gateway;
use crate::claims::Claim;
use crate::protocol::{
    AssistView, ClientMessage, ErrorCode, MAX_MESSAGE, ProtocolError, Role, ServerMessage, Timing,
    parse,
};
use crate::view::{Mirror, StepView, TrialView};

/// `GET /api/v1/ws`.
pub async fn upgrade(State(gw): State<Gateway>, ws: WebSocketUpgrade) -> Response {
    ws.max_message_size(MAX_MESSAGE)
        .on_upgrade(move |socket| run(gw, socket))
}

/// Why a session loop returned.
enum Exit {
    /// The browser went away (or the gateway stops): close.
    Closed,
    /// The trial ended (or its stream did): close after the last message.
    Done,
}

/// What one received WebSocket message is.
enum Received {
    Message(ClientMessage),
    Refused(ProtocolError),
    Gone,
    Nothing,
}

async fn receive(socket: &mut WebSocket) -> Received {
    match socket.recv().await {
        None | Some(Err(_)) | Some(Ok(Message::Close(_))) => Received::Gone,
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
async fn send(socket: &mut WebSocket, message: &ServerMessage) -> bool {
    socket
        .send(Message::Text(message.to_text().into()))
        .await
        .is_ok()
}

async fn run(gw: Gateway, mut socket: WebSocket) {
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
                watch_trial(&gw, &mut socket, &trial, &mut stop).await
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

/// A trial and a mirror of its world at the start.
async fn load(
    orchestrator: &mut v1::orchestrator_client::OrchestratorClient<Channel>,
    trial_id: &str,
) -> Result<(v1::Trial, Mirror), ProtocolError> {
    let trial = orchestrator
        .get_trial(v1::GetTrialRequest {
            id: trial_id.to_owned(),
        })
        .await
        .map_err(|s| from_status(&s))?
        .into_inner();
    let mirror = Mirror::new(&trial)
        .map_err(|e| ProtocolError::new(ErrorCode::Unavailable, e.to_string()))?;
    Ok((trial, mirror))
}

/// Where an operator's session stands between messages.
#[derive(Default)]
struct Turn {
    /// The step waiting for the operator's action.
    waiting: Option<u32>,
    /// The last step the operator acted in.
    acted: Option<u32>,
}

impl Turn {
    /// Checks an action for `step` and marks it sent.
    fn act(&mut self, step: u32) -> Result<(), ProtocolError> {
        match self.waiting {
            Some(w) if w == step => {
                self.waiting = None;
                self.acted = Some(step);
                Ok(())
            }
            _ if self.acted == Some(step) => Err(ProtocolError::new(
                ErrorCode::AlreadyActed,
                format!("step {step} already has its action"),
            )),
            Some(w) => Err(ProtocolError::new(
                ErrorCode::WrongStep,
                format!("action for step {step}, but step {w} is waiting"),
            )),
            None => Err(ProtocolError::new(
                ErrorCode::WrongStep,
                format!("action for step {step}, but no step is waiting for one"),
            )),
        }
    }
}

async fn play(
    gw: &Gateway,
    socket: &mut WebSocket,
    trial_id: &str,
    claim: Claim,
    stop: &mut watch::Receiver<bool>,
) -> Result<Exit, ProtocolError> {
    let mut orchestrator = gw.orchestrator();
    let (trial, mut mirror) = load(&mut orchestrator, trial_id).await?;
    let view = TrialView::new(&trial);
    let adjustable = view.assist.adjustable;
    let timeout_ms = (view.human_timeout_ms > 0).then_some(view.human_timeout_ms);
    let join = v1::JoinTrialRequest {
        kind: Some(v1::join_trial_request::Kind::Join(v1::Join {
            trial_id: trial_id.to_owned(),
            name: claim.operator.clone(),
        })),
    };
    let mut replaced = gw.take_over(trial_id);
    let (mut frames, requests) = join_when_free(&mut orchestrator, join).await?;
    let welcome = ServerMessage::Welcome {
        role: Role::Operator,
        trial: Box::new(view),
        frame: mirror.frame(),
        timing: Some(claim.timing),
    };
    if !send(socket, &welcome).await {
        return Ok(Exit::Closed);
    }
    tracing::info!(trial = %trial_id, operator = %claim.operator, "operator joined");
    let tick = match claim.timing {
        Timing::Realtime { tick_ms } => Some(Duration::from_millis(tick_ms)),
        Timing::Lockstep => None,
    };
    let mut turn = Turn::default();
    let mut held: Option<i8> = None;
    let mut next_tick: Option<Instant> = None;
    let mut last_tick = Instant::now();
    loop {
        let timer = async {
            match next_tick {
                Some(t) => tokio::time::sleep_until(t).await,
                None => std::future::pending().await,
            }
        };
        let reply: Option<ServerMessage> = tokio::select! {
            _ = stop.changed() => return Ok(Exit::Closed),
            _ = &mut replaced => {
                let gone = ProtocolError::new(
                    ErrorCode::Replaced,
                    "this trial was opened on another page, which plays it now",
                );
                send(socket, &gone.into()).await;
                tracing::info!(trial = %trial_id, "operator session taken over");
                return Ok(Exit::Done);
            }
            () = timer => {
                next_tick = None;
                last_tick = Instant::now();
                match turn.waiting {
                    Some(step) => {
                        let _ = turn.act(step);
                        // `hold` was validated when it came in.
                        let action = held
                            .and_then(|a| wire_action(a).ok())
                            .unwrap_or(v1::Action::Unspecified);
                        let frame = v1::JoinTrialRequest {
                            kind: Some(v1::join_trial_request::Kind::Action(v1::HumanActionFrame {
                                step,
                                action: action as i32,
                            })),
                        };
                        if requests.send(frame).await.is_err() {
                            return Ok(Exit::Done);
                        }
                        None
                    }
                    None => None,
                }
            }
            frame = frames.message() => match frame {
                Ok(Some(v1::JoinTrialResponse { kind: Some(kind) })) => match kind {
                    Frame::Observation(o) => {
                        turn.waiting = Some(o.step);
                        if let Some(period) = tick {
                            next_tick = Some((last_tick + period).max(Instant::now()));
                        }
                        Some(ServerMessage::Observation {
                            step: o.step,
                            frame: mirror.observe(&o),
                            agent_action: crate::view::action_of(o.agent_action).map(|a| a.index() as u8),
                            z1: o.z1,
                            timeout_ms,
                        })
                    }
                    Frame::Step(s) => {
                        // A step the human timeout took has no action of ours.
                        turn.waiting = None;
                        Some(ServerMessage::Step(Box::new(StepView::new(&s, &mut mirror))))
                    }
                    Frame::Assist(a) => Some(ServerMessage::Assist(assist_view(&a, adjustable))),
                    Frame::Error(e) => Some(from_frame(&e).into()),
                    Frame::Ended(t) => {
                        gw.claims().forget(&t.id);
                        gw.forget_operator(&t.id);
                        let ended = ServerMessage::Ended { trial: Box::new(TrialView::new(&t)) };
                        send(socket, &ended).await;
                        tracing::info!(trial = %trial_id, "operator's trial ended");
                        return Ok(Exit::Done);
                    }
                },
                Ok(Some(_)) => None,
                Ok(None) | Err(_) => {
                    let gone = ProtocolError::new(
                        ErrorCode::Unavailable,
                        "the orchestrator ended the trial's stream",
                    );
                    send(socket, &gone.into()).await;
                    return Ok(Exit::Done);
                }
            },
            received = receive(socket) => match received {
                Received::Gone => return Ok(Exit::Closed),
                Received::Nothing => None,
                Received::Refused(e) => Some(e.into()),
                Received::Message(m) => operator_message(m, tick.is_some(), &mut turn, &mut held, &requests).await,
            },
        };
        if let Some(reply) = reply
            && !send(socket, &reply).await
        {
            return Ok(Exit::Closed);
        }
    }
}

/// How long a taking-over session waits for the old one's `JoinTrial`
/// stream to free the human slot.
const TAKE_OVER: Duration = Duration::from_secs(3);

/// The frames of a `JoinTrial` stream and where to send the client's.
type Joined = (
    tonic::Streaming<v1::JoinTrialResponse>,
    mpsc::Sender<v1::JoinTrialRequest>,
);

/// Opens `JoinTrial`, retrying while the slot is still held by a session
/// that was just told to end.
async fn join_when_free(
    orchestrator: &mut v1::orchestrator_client::OrchestratorClient<Channel>,
    join: v1::JoinTrialRequest,
) -> Result<Joined, ProtocolError> {
    let deadline = Instant::now() + TAKE_OVER;
    loop {
        let (requests, outgoing) = mpsc::channel(16);
        // The channel is fresh: there is room.
        let _ = requests.try_send(join.clone());
        match orchestrator.join_trial(ReceiverStream::new(outgoing)).await {
            Ok(frames) => return Ok((frames.into_inner(), requests)),
            Err(s) if s.code() == Code::AlreadyExists && Instant::now() < deadline => {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            Err(s) => return Err(from_status(&s)),
        }
    }
}

/// Handles one message of a joined operator; the reply, if any.
async fn operator_message(
    message: ClientMessage,
    realtime: bool,
    turn: &mut Turn,
    held: &mut Option<i8>,
    requests: &mpsc::Sender<v1::JoinTrialRequest>,
) -> Option<ServerMessage> {
    let request = match message {
        ClientMessage::Ping => return Some(ServerMessage::Pong),
        ClientMessage::Join { .. } | ClientMessage::Watch { .. } => {
            return Some(
                ProtocolError::new(ErrorCode::OutOfOrder, "this socket has joined a trial").into(),
            );
        }
        ClientMessage::Hold { action } => {
            if !realtime {
                return Some(
                    ProtocolError::new(
                        ErrorCode::OutOfOrder,
                        "`hold` is for real-time trials; this one steps on `action`",
                    )
                    .into(),
                );
            }
            if let Some(a) = action
                && let Err(e) = wire_action(a)
            {
                return Some(e.into());
            }
            *held = action;
            return None;
        }
        ClientMessage::Action { step, action } => {
            if realtime {
                return Some(
                    ProtocolError::new(
                        ErrorCode::OutOfOrder,
                        "this trial steps in real time: send `hold` with the arrow held",
                    )
                    .into(),
                );
            }
            let action = match wire_action(action) {
                Ok(a) => a,
                Err(e) => return Some(e.into()),
            };
            if let Err(e) = turn.act(step) {
                return Some(e.into());
            }
            v1::join_trial_request::Kind::Action(v1::HumanActionFrame {
                step,
                action: action as i32,
            })
        }
        ClientMessage::Assist {
            c1,
            c2,
            override_enabled,
            override_probability,
        } => v1::join_trial_request::Kind::Assist(v1::AssistSettings {
            c1,
            c2,
            override_enabled,
            override_probability,
            r1_scale: v1::R1Scale::Unspecified as i32,
        }),
    };
    // The orchestrator answers (or the trial's end closes the stream).
    let _ = requests
        .send(v1::JoinTrialRequest {
            kind: Some(request),
        })
        .await;
    None
}

async fn watch_trial(
    gw: &Gateway,
    socket: &mut WebSocket,
    trial_id: &str,
    stop: &mut watch::Receiver<bool>,
) -> Result<Exit, ProtocolError> {
    let mut orchestrator = gw.orchestrator();
    let (trial, mut mirror) = load(&mut orchestrator, trial_id).await?;
    let mut events = orchestrator
        .watch_trial(v1::WatchTrialRequest {
            id: trial_id.to_owned(),
        })
        .await
        .map_err(|s| from_status(&s))?
        .into_inner();
    let welcome = ServerMessage::Welcome {
        role: Role::Watcher,
        trial: Box::new(TrialView::new(&trial)),
        frame: mirror.frame(),
        timing: None,
    };
    if !send(socket, &welcome).await {
        return Ok(Exit::Closed);
    }
    loop {
        let reply = tokio::select! {
            _ = stop.changed() => return Ok(Exit::Closed),
            event = events.message() => match event {
                Ok(Some(v1::TrialEvent { kind: Some(v1::trial_event::Kind::Step(s)) })) => {
                    ServerMessage::Step(Box::new(StepView::new(&s, &mut mirror)))
                }
                Ok(Some(v1::TrialEvent { kind: Some(v1::trial_event::Kind::Ended(t)) })) => {
                    send(socket, &ServerMessage::Ended { trial: Box::new(TrialView::new(&t)) }).await;
                    return Ok(Exit::Done);
                }
                Ok(Some(_)) => continue,
                Ok(None) | Err(_) => {
                    let gone = ProtocolError::new(ErrorCode::Unavailable, "the trial's stream ended");
                    send(socket, &gone.into()).await;
                    return Ok(Exit::Done);
                }
            },
            received = receive(socket) => match received {
                Received::Gone => return Ok(Exit::Closed),
                Received::Nothing => continue,
                Received::Refused(e) => e.into(),
                Received::Message(ClientMessage::Ping) => ServerMessage::Pong,
                Received::Message(_) => {
                    ProtocolError::new(ErrorCode::OutOfOrder, "a watcher only watches (and pings)").into()
                }
            },
        };
        if !send(socket, &reply).await {
            return Ok(Exit::Closed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_action_per_step_and_only_for_the_waiting_one() {
        let mut turn = Turn::default();
        assert_eq!(turn.act(0).unwrap_err().code, ErrorCode::WrongStep);
        turn.waiting = Some(0);
        assert_eq!(turn.act(1).unwrap_err().code, ErrorCode::WrongStep);
        turn.act(0).unwrap();
        assert_eq!(turn.act(0).unwrap_err().code, ErrorCode::AlreadyActed);
        turn.waiting = Some(1);
        // A late repeat of the last step's key is still a repeat.
        assert_eq!(turn.act(0).unwrap_err().code, ErrorCode::AlreadyActed);
        assert_eq!(turn.act(2).unwrap_err().code, ErrorCode::WrongStep);
        turn.act(1).unwrap();
    }

    #[test]
    fn page_actions_map_onto_the_wire() {
        assert_eq!(wire_action(-1).unwrap(), v1::Action::Unspecified);
        assert_eq!(wire_action(0).unwrap(), v1::Action::Left);
        assert_eq!(wire_action(3).unwrap(), v1::Action::Back);
        assert_eq!(wire_action(4).unwrap_err().code, ErrorCode::BadAction);
    }
}
