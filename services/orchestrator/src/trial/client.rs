//! The client-actor handshake: showing a person the observation and
//! waiting for their action, joins and leaves, bad frames, and operator
//! changes to the autonomy settings.

use tandem_env::{AssistConfig, HumanAction};
use tandem_proto::v1::{self, join_trial_response::Kind as Frame};
use tokio::sync::watch;
use tonic::Code;

use super::runner::Runner;
use super::{ClientEvent, FrameSender, HumanSource, Stop};
use crate::config::{assist_from_proto, assist_to_proto};
use tandem_proto::wire::human_from_wire;

/// The client actor's state inside the task.
pub(super) struct ClientState {
    pub(super) session: Option<u64>,
    pub(super) frames: Option<FrameSender>,
    pub(super) joined_once: bool,
    /// The autonomy settings in force (the operator may change them).
    pub(super) assist: AssistConfig,
}

pub(super) enum Wait {
    Action(HumanAction),
    Cancelled,
}

impl Runner {
    /// Shows `frame` to the client and waits for its action, the human
    /// timeout, or the end. Joins, leaves and bad frames are handled here.
    pub(super) async fn wait_for_client(
        &mut self,
        tick: u32,
        frame: v1::ObservationFrame,
        client: &mut ClientState,
        cancel: &mut watch::Receiver<Option<Stop>>,
    ) -> Wait {
        let HumanSource::Client(events) = &mut self.human else {
            unreachable!("only client trials wait for a client")
        };
        let show = |frames: &FrameSender| {
            let _ = frames.try_send(Ok(v1::JoinTrialResponse {
                kind: Some(Frame::Observation(frame.clone())),
            }));
        };
        if let Some(frames) = &client.frames {
            show(frames);
        }
        let timeout = self.handle.config.human_timeout();
        // Before anyone joined, the trial waits (state WAITING_FOR_HUMAN);
        // the clock starts when someone is there to act.
        let mut deadline = timeout
            .filter(|_| client.joined_once)
            .map(|t| tokio::time::Instant::now() + t);
        loop {
            let timer = async {
                match deadline {
                    Some(d) => tokio::time::sleep_until(d).await,
                    None => std::future::pending().await,
                }
            };
            tokio::select! {
                _ = cancel.changed() => return Wait::Cancelled,
                () = timer => return Wait::Action(None),
                event = events.recv() => match event {
                    None => return Wait::Cancelled,
                    Some(ClientEvent::Joined { session, name, frames }) => {
                        show(&frames);
                        client.session = Some(session);
                        client.frames = Some(frames);
                        client.joined_once = true;
                        if deadline.is_none() {
                            deadline = timeout.map(|t| tokio::time::Instant::now() + t);
                        }
                        self.handle.set_client(if name.is_empty() { format!("session-{session}") } else { name });
                    }
                    Some(ClientEvent::Left { session }) => {
                        if client.session == Some(session) {
                            client.session = None;
                            client.frames = None;
                        }
                    }
                    Some(ClientEvent::Action { session, frame: f }) => {
                        if client.session != Some(session) {
                            continue;
                        }
                        let error = |code: Code, message: String| v1::JoinTrialResponse {
                            kind: Some(Frame::Error(v1::ErrorFrame { code: code as i32, message })),
                        };
                        let reply = if f.step != tick {
                            error(
                                Code::FailedPrecondition,
                                format!("action for step {}, but the trial is at step {tick}", f.step),
                            )
                        } else if let Some(a) = human_from_wire(f.action) {
                            return Wait::Action(a);
                        } else {
                            error(
                                Code::InvalidArgument,
                                format!("action {} is out of range (0 none, 1 left, 2 right, 3 front, 4 back)", f.action),
                            )
                        };
                        if let Some(frames) = &client.frames {
                            let _ = frames.try_send(Ok(reply));
                        }
                    }
                    Some(ClientEvent::Assist { session, settings }) => {
                        if client.session != Some(session) {
                            continue;
                        }
                        let reply = if self.handle.config.operator_assist {
                            match assist_from_proto(&settings) {
                                Ok(mut assist) => {
                                    // The R1 scale is the trial's unless the operator names one.
                                    if settings.r1_scale == v1::R1Scale::Unspecified as i32 {
                                        assist.r1_scale = client.assist.r1_scale;
                                    }
                                    tracing::info!(trial = %self.handle.id, c1 = assist.c1, c2 = assist.c2, "operator changed the autonomy settings");
                                    let frame = Frame::Assist(assist_to_proto(&assist));
                                    client.assist = assist;
                                    frame
                                }
                                Err(status) => Frame::Error(v1::ErrorFrame { code: status.code() as i32, message: status.message().to_owned() }),
                            }
                        } else {
                            Frame::Error(v1::ErrorFrame {
                                code: Code::FailedPrecondition as i32,
                                message: format!("trial {} does not let its operator change the autonomy settings", self.handle.id),
                            })
                        };
                        if let Some(frames) = &client.frames {
                            let _ = frames.try_send(Ok(v1::JoinTrialResponse { kind: Some(reply) }));
                        }
                    }
                }
            }
        }
    }
}
