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
use crate::view::{AssistView, Board, StepView, TrialView};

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

/// A joined operator's side of the trial between messages: the board, the
/// step waiting for an action, the held arrow and the real-time ticks.
struct Player {
    board: Board,
    turn: Turn,
    /// The arrow held (real time), sent at each tick.
    held: Option<i8>,
    /// A real-time trial's tick.
    tick: Option<Duration>,
    next_tick: Option<Instant>,
    last_tick: Instant,
    /// Whether the operator may change the assist settings.
    adjustable: bool,
    /// The human timeout the page counts down, if any.
    timeout_ms: Option<u64>,
    /// Where the operator's frames go.
    requests: mpsc::Sender<v1::JoinTrialRequest>,
}

/// What a frame of the orchestrator's asks of the session.
enum Next {
    /// Go on (with this message for the page, if any).
    Reply(Option<ServerMessage>),
    /// The trial ended.
    Ended(Box<v1::Trial>),
    /// The stream ended or broke, or the operator's frames cannot be sent.
    Gone,
}

impl Player {
    /// The player of the trial shown as `view`, on `board`, timed by
    /// `timing`; its frames go to `requests`.
    fn new(
        board: Board,
        view: &TrialView,
        timing: Timing,
        requests: mpsc::Sender<v1::JoinTrialRequest>,
    ) -> Self {
        Self {
            adjustable: view.assist.adjustable,
            timeout_ms: (view.human_timeout_ms > 0).then_some(view.human_timeout_ms),
            tick: match timing {
                Timing::Realtime { tick_ms } => Some(Duration::from_millis(tick_ms)),
                Timing::Lockstep => None,
            },
            board,
            turn: Turn::default(),
            held: None,
            next_tick: None,
            last_tick: Instant::now(),
            requests,
        }
    }

    /// A tick of a real-time trial: the waiting step gets the held arrow
    /// (or no action).
    async fn on_tick(&mut self) -> Next {
        self.next_tick = None;
        self.last_tick = Instant::now();
        let Some(step) = self.turn.waiting else {
            return Next::Reply(None);
        };
        let _ = self.turn.act(step);
        // `hold` was validated when it came in.
        let action = self
            .held
            .and_then(|a| wire_action(a).ok())
            .unwrap_or(v1::Action::Unspecified);
        let frame = v1::JoinTrialRequest {
            kind: Some(v1::join_trial_request::Kind::Action(v1::HumanActionFrame {
                step,
                action: action as i32,
            })),
        };
        if self.requests.send(frame).await.is_err() {
            return Next::Gone;
        }
        Next::Reply(None)
    }

    /// A frame of the trial's `JoinTrial` stream, as the page sees it.
    fn on_frame(&mut self, kind: Frame) -> Next {
        Next::Reply(Some(match kind {
            Frame::Observation(o) => {
                self.turn.waiting = Some(o.step);
                if let Some(period) = self.tick {
                    self.next_tick = Some((self.last_tick + period).max(Instant::now()));
                }
                ServerMessage::Observation {
                    step: o.step,
                    frame: self.board.observe(&o),
                    agent_action: crate::view::index_of(o.agent_action),
                    agent_responses: o
                        .agent_responses
                        .iter()
                        .map(|&a| crate::view::index_of(a))
                        .collect(),
                    z1: o.z1,
                    timeout_ms: self.timeout_ms,
                }
            }
            Frame::Step(s) => {
                // A step the human timeout took has no action of ours.
                self.turn.waiting = None;
                ServerMessage::Step(Box::new(StepView::new(&s, &mut self.board)))
            }
            Frame::Assist(a) => ServerMessage::Assist(AssistView::new(&a, self.adjustable)),
            Frame::Error(e) => from_frame(&e).into(),
            Frame::Ended(t) => return Next::Ended(Box::new(t)),
        }))
    }

    /// A message of the operator's.
    async fn on_message(&mut self, message: ClientMessage) -> Option<ServerMessage> {
        let realtime = self.tick.is_some();
        operator_message(
            message,
            realtime,
            &mut self.turn,
            &mut self.held,
            &self.requests,
        )
        .await
    }

    /// Until the next tick (for ever when none is due).
    async fn until_tick(next_tick: Option<Instant>) {
        match next_tick {
            Some(t) => tokio::time::sleep_until(t).await,
            None => std::future::pending().await,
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
    let (trial, board) = load(&mut orchestrator, trial_id).await?;
    let view = TrialView::new(&trial);
    // Who plays, as the pages name them: a study participant by their
    // alias, never their code (it is their link's credential).
    let who = view.operator.clone();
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
    let mut player = Player::new(board, &view, claim.timing, requests);
    let welcome = ServerMessage::Welcome {
        role: Role::Operator,
        trial: Box::new(view),
        frame: player.board.frame(),
        timing: Some(claim.timing),
        crane: player.board.crane(),
    };
    if !send(socket, &welcome).await {
        return gone().await;
    }
    tracing::info!(trial = %trial_id, operator = %who, "operator joined");
    tokio::spawn(presence(gw, &trial, true));
    loop {
        let next = tokio::select! {
            () = stop.cancelled() => return Ok(Exit::Closed),
            _ = &mut replaced => {
                tracing::info!(trial = %trial_id, "operator session taken over");
                let why = "this trial was opened on another page, which plays it now";
                return farewell(socket, ErrorCode::Replaced, why).await;
            }
            () = Player::until_tick(player.next_tick) => player.on_tick().await,
            frame = frames.message() => match frame {
                Ok(Some(v1::JoinTrialResponse { kind: Some(kind) })) => player.on_frame(kind),
                Ok(Some(_)) => Next::Reply(None),
                Ok(None) | Err(_) => {
                    let why = "the orchestrator ended the trial's stream";
                    return farewell(socket, ErrorCode::Unavailable, why).await;
                }
            },
            received = receive(socket) => Next::Reply(match received {
                Received::Gone => return gone().await,
                Received::Nothing => None,
                Received::Refused(e) => Some(e.into()),
                Received::Message(m) => player.on_message(m).await,
            }),
        };
        match next {
            Next::Reply(Some(reply)) if !send(socket, &reply).await => return gone().await,
            Next::Reply(_) => {}
            Next::Ended(t) => {
                ended(gw, socket, &t).await;
                return Ok(Exit::Done);
            }
            Next::Gone => return Ok(Exit::Done),
        }
    }
}

/// Tells the page why its session ends here.
async fn farewell(
    socket: &mut impl Socket,
    code: ErrorCode,
    why: &str,
) -> Result<Exit, ProtocolError> {
    send(socket, &ProtocolError::new(code, why).into()).await;
    Ok(Exit::Done)
}

/// Trial `t` ended: its claims are forgotten, and the page told.
async fn ended(gw: &Gateway, socket: &mut impl Socket, t: &v1::Trial) {
    gw.claims().forget(&t.id);
    gw.forget_operator(&t.id);
    let ended = ServerMessage::Ended {
        trial: Box::new(TrialView::new(t)),
    };
    send(socket, &ended).await;
    tracing::info!(trial = %t.id, "operator's trial ended");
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
