//! The client-actor link: showing a person the observation and waiting for
//! their action, joins and leaves, bad frames, operator changes to the
//! autonomy settings, and the frames a joined client gets.

use tandem_env::{AssistConfig, HumanAction};
use tandem_proto::v1::{self, join_trial_response::Kind as Frame};
use tandem_wire::{human_from_wire, human_to_wire};
use tokio::sync::{mpsc, watch};
use tokio::time::Instant;
use tonic::Code;

use super::decide::{Decider, Decision, Moment};
use super::events::{ClientEvent, FrameSender};
use super::handle::{Stop, TrialHandle};
use crate::config::{assist_from_proto, assist_to_proto};
use crate::peers::PeerError;

/// A client trial's link to whoever holds its human slot.
pub(super) struct ClientLink {
    events: mpsc::Receiver<ClientEvent>,
    session: Option<u64>,
    frames: Option<FrameSender>,
    joined_once: bool,
}

/// How a client's turn ended.
pub(super) enum Answer {
    /// The client's proposal (`None`: the human timeout passed), the
    /// decision for it, and when it arrived.
    Acted {
        human: HumanAction,
        decision: Decision,
        started: std::time::Instant,
    },
    /// The trial was asked to stop meanwhile.
    Stopped,
}

impl ClientLink {
    /// A link over the service's `events` for this trial; nobody joined yet.
    pub(super) fn new(events: mpsc::Receiver<ClientEvent>) -> Self {
        Self {
            events,
            session: None,
            frames: None,
            joined_once: false,
        }
    }

    /// One step's turn: the decision for each possible proposal (so the
    /// step happens the moment the key arrives), the observation shown,
    /// then the client's action, its human timeout, or a stop.
    ///
    /// # Errors
    /// A peer's failure other than being unreachable.
    pub(super) async fn turn(
        &mut self,
        decider: &Decider,
        at: &Moment<'_>,
        tick: u32,
        handle: &TrialHandle,
        assist: &mut AssistConfig,
        stop: &mut watch::Receiver<Option<Stop>>,
    ) -> Result<Answer, PeerError> {
        let mut options = decider.decide_all(at).await?;
        let shown = &options[0];
        let agent_responses = if decider.manual() {
            Vec::new()
        } else {
            options
                .iter()
                .map(|d| human_to_wire(d.agent) as i32)
                .collect()
        };
        let frame = v1::ObservationFrame {
            step: tick,
            state: at.current.state.clone(),
            trees: at.world.trees().iter().map(|&t| u32::from(t)).collect(),
            agent_action: human_to_wire(shown.agent) as i32,
            agent_responses,
            z1: shown.z1.clone(),
            durable_steps: handle.durable_steps(),
        };
        Ok(match self.wait(handle, tick, frame, assist, stop).await {
            None => Answer::Stopped,
            Some(human) => Answer::Acted {
                started: std::time::Instant::now(),
                decision: options.swap_remove(human.map_or(0, |a| a.index() + 1)),
                human,
            },
        })
    }

    /// Sends a step to the joined client; a client gone is forgotten.
    pub(super) async fn send_step(&mut self, step: v1::Step) {
        if let Some(frames) = &self.frames
            && frames
                .send(Ok(v1::JoinTrialResponse {
                    kind: Some(Frame::Step(step)),
                }))
                .await
                .is_err()
        {
            self.frames = None;
        }
    }

    /// Sends the joined client the trial's last frame.
    pub(super) async fn end(&self, last: Result<v1::JoinTrialResponse, tonic::Status>) {
        if let Some(frames) = &self.frames {
            let _ = frames.send(last).await;
        }
    }

    /// Shows `frame` to the client and waits for its action (`None` inside:
    /// the human timeout), or a stop (`None`). Joins, leaves, bad frames and
    /// autonomy changes are handled here.
    async fn wait(
        &mut self,
        handle: &TrialHandle,
        tick: u32,
        frame: v1::ObservationFrame,
        assist: &mut AssistConfig,
        stop: &mut watch::Receiver<Option<Stop>>,
    ) -> Option<HumanAction> {
        let show = |frames: &FrameSender| {
            let _ = frames.try_send(Ok(v1::JoinTrialResponse {
                kind: Some(Frame::Observation(frame.clone())),
            }));
        };
        if let Some(frames) = &self.frames {
            show(frames);
        }
        let timeout = handle.config.human_timeout();
        // Before anyone joined, the trial waits (state WAITING_FOR_HUMAN);
        // the clock starts when someone is there to act.
        let mut deadline = timeout
            .filter(|_| self.joined_once)
            .map(|t| Instant::now() + t);
        loop {
            let timer = async {
                match deadline {
                    Some(d) => tokio::time::sleep_until(d).await,
                    None => std::future::pending().await,
                }
            };
            let event = tokio::select! {
                _ = stop.changed() => return None,
                () = timer => return Some(None),
                event = self.events.recv() => event?,
            };
            let reply = match event {
                ClientEvent::Joined {
                    session,
                    name,
                    frames,
                } => {
                    show(&frames);
                    self.session = Some(session);
                    self.frames = Some(frames);
                    self.joined_once = true;
                    if deadline.is_none() {
                        deadline = timeout.map(|t| Instant::now() + t);
                    }
                    handle.set_client(if name.is_empty() {
                        format!("session-{session}")
                    } else {
                        name
                    });
                    continue;
                }
                ClientEvent::Left { session } => {
                    if self.session == Some(session) {
                        self.session = None;
                        self.frames = None;
                    }
                    continue;
                }
                ClientEvent::Action { session, frame } if self.session == Some(session) => {
                    match action(&frame, tick) {
                        Ok(a) => return Some(a),
                        Err(refused) => Frame::Error(refused),
                    }
                }
                ClientEvent::Assist { session, settings } if self.session == Some(session) => {
                    Self::change_assist(handle, &settings, assist)
                }
                // From a session that no longer holds the slot.
                ClientEvent::Action { .. } | ClientEvent::Assist { .. } => continue,
            };
            if let Some(frames) = &self.frames {
                let _ = frames.try_send(Ok(v1::JoinTrialResponse { kind: Some(reply) }));
            }
        }
    }

    /// The operator's new autonomy `settings`, in force from the next step
    /// when the trial lets its operator change them; the frame that says
    /// so, or why not.
    fn change_assist(
        handle: &TrialHandle,
        settings: &v1::AssistSettings,
        assist: &mut AssistConfig,
    ) -> Frame {
        if !handle.config.operator_assist {
            return Frame::Error(refusal(
                Code::FailedPrecondition,
                format!(
                    "trial {} does not let its operator change the autonomy settings",
                    handle.id
                ),
            ));
        }
        match assist_from_proto(settings) {
            Ok(mut asked) => {
                // The R1 scale is the trial's unless the operator names one.
                if settings.r1_scale == v1::R1Scale::Unspecified as i32 {
                    asked.r1_scale = assist.r1_scale;
                }
                tracing::info!(trial = %handle.id, c1 = asked.c1, c2 = asked.c2, "operator changed the autonomy settings");
                *assist = asked;
                Frame::Assist(assist_to_proto(assist))
            }
            Err(e) => Frame::Error(refusal(Code::InvalidArgument, e.to_string())),
        }
    }
}

/// The proposal of action frame `f` at step `tick`, or the error frame's
/// refusal.
fn action(f: &v1::HumanActionFrame, tick: u32) -> Result<HumanAction, v1::ErrorFrame> {
    if f.step != tick {
        return Err(refusal(
            Code::FailedPrecondition,
            format!(
                "action for step {}, but the trial is at step {tick}",
                f.step
            ),
        ));
    }
    human_from_wire(f.action).ok_or_else(|| {
        refusal(
            Code::InvalidArgument,
            format!(
                "action {} is out of range (0 none, 1 left, 2 right, 3 front, 4 back)",
                f.action
            ),
        )
    })
}

fn refusal(code: Code, message: String) -> v1::ErrorFrame {
    v1::ErrorFrame {
        code: code as i32,
        message,
    }
}
