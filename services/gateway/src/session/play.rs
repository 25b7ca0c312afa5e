//! A play session: the operator's JoinTrial stream, one validated action a
//! step, real-time ticks, and taking over a slot from an older session.

use std::time::Duration;

use tandem_proto::v1;
use tandem_proto::v1::join_trial_response::Kind as Frame;
use tandem_serving::auth::AuthChannel;
use tokio::sync::mpsc;
use tokio::time::Instant;
use tokio_stream::wrappers::ReceiverStream;
use tokio_util::sync::CancellationToken;
use tonic::Code;

use crate::Gateway;
use crate::claims::Claim;
use crate::protocol::{ClientMessage, ErrorCode, ProtocolError, Role, ServerMessage, Timing};
use crate::study::participant::presence;
use crate::view::{AssistView, StepView, TrialView};

use super::orchestrator::{from_frame, from_status, load, wire_action};
use super::socket::{Exit, Received, Socket, receive, send};

/// Where an operator's session stands between messages.
#[derive(Default)]
pub(super) struct Turn {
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

pub(super) async fn play(
    gw: &Gateway,
    socket: &mut impl Socket,
    trial_id: &str,
    claim: Claim,
    stop: &CancellationToken,
) -> Result<Exit, ProtocolError> {
    let mut orchestrator = gw.orchestrator();
    let (trial, mut board) = load(&mut orchestrator, trial_id).await?;
    let view = TrialView::new(&trial);
    // Who plays, as the pages name them: a study participant by their
    // alias, never their code (it is their link's credential).
    let who = view.operator.clone();
    let adjustable = view.assist.adjustable;
    let timeout_ms = (view.human_timeout_ms > 0).then_some(view.human_timeout_ms);
    let join = v1::JoinTrialRequest {
        kind: Some(v1::join_trial_request::Kind::Join(v1::Join {
            trial_id: trial_id.to_owned(),
            name: claim.operator.clone(),
        })),
    };
    let (session, mut replaced) = gw.take_over(trial_id);
    // The page went away: the trial waits for it to come back, for a time
    // (and a study participant's export says they left).
    let joined = &trial;
    let gone = || async move {
        gw.abandoned(trial_id, session);
        presence(gw, joined, false).await;
        Ok(Exit::Closed)
    };
    let (mut frames, requests) = join_when_free(&mut orchestrator, join).await?;
    let welcome = ServerMessage::Welcome {
        role: Role::Operator,
        trial: Box::new(view),
        frame: board.frame(),
        timing: Some(claim.timing),
        crane: board.crane(),
    };
    if !send(socket, &welcome).await {
        return gone().await;
    }
    tracing::info!(trial = %trial_id, operator = %who, "operator joined");
    tokio::spawn(presence(gw, &trial, true));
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
            () = stop.cancelled() => return Ok(Exit::Closed),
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
                            frame: board.observe(&o),
                            agent_action: crate::view::index_of(o.agent_action),
                            agent_responses: o
                                .agent_responses
                                .iter()
                                .map(|&a| crate::view::index_of(a))
                                .collect(),
                            z1: o.z1,
                            timeout_ms,
                        })
                    }
                    Frame::Step(s) => {
                        // A step the human timeout took has no action of ours.
                        turn.waiting = None;
                        Some(ServerMessage::Step(Box::new(StepView::new(&s, &mut board))))
                    }
                    Frame::Assist(a) => Some(ServerMessage::Assist(AssistView::new(&a, adjustable))),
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
                Received::Gone => return gone().await,
                Received::Nothing => None,
                Received::Refused(e) => Some(e.into()),
                Received::Message(m) => operator_message(m, tick.is_some(), &mut turn, &mut held, &requests).await,
            },
        };
        if let Some(reply) = reply
            && !send(socket, &reply).await
        {
            return gone().await;
        }
    }
}

/// How long a taking-over session waits for the old one's `JoinTrial`
/// stream to free the human slot.
pub(super) const TAKE_OVER: Duration = Duration::from_secs(3);

/// The frames of a `JoinTrial` stream and where to send the client's.
pub(super) type Joined = (
    tonic::Streaming<v1::JoinTrialResponse>,
    mpsc::Sender<v1::JoinTrialRequest>,
);

/// Opens `JoinTrial`, retrying while the slot is still held by a session
/// that was just told to end.
pub(super) async fn join_when_free(
    orchestrator: &mut v1::orchestrator_client::OrchestratorClient<AuthChannel>,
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
pub(super) async fn operator_message(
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

#[cfg(test)]
mod tests;
