//! The browser's WebSocket protocol, version 1 (`web/PROTOCOL.md` is its
//! reference): JSON text messages, each an object with `"v": 1` and a
//! `"type"`. Parsing is strict (unknown types, missing or extra fields, a
//! wrong version are errors with a code the page can show), so a bad message
//! is answered, never guessed at.

use serde::{Deserialize, Serialize};

use crate::crane::CraneView;
use crate::view::{AssistView, Frame, StepView, TrialView};

/// The protocol version every message carries.
pub const VERSION: u32 = 1;

/// Largest message a browser may send (bytes): a longer one is answered
/// with `bad_message` and the session goes on.
pub const MAX_MESSAGE: usize = 4096;

/// Largest message the socket reads at all (bytes): past it the gateway
/// closes the socket (1009, "message too big") rather than hold it in
/// memory. Far above [`MAX_MESSAGE`], so a page that sends too much is
/// told so first.
pub const MAX_FRAME: usize = 64 * 1024;

/// What a browser sends.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ClientMessage {
    /// Take the human slot of a trial with the operator token the lobby gave.
    Join {
        /// Trial id.
        trial: String,
        /// The operator token of that trial.
        token: String,
    },
    /// Follow a trial as a spectator (any trial; steps from the first).
    Watch {
        /// Trial id.
        trial: String,
    },
    /// The operator's action for the step the latest observation announced:
    /// 0 left, 1 right, 2 front, 3 back, -1 no action.
    Action {
        /// The step it is for.
        step: u32,
        /// The action index.
        action: i8,
    },
    /// Real-time trials: the arrow held now (`null` when none is).
    Hold {
        /// The action index, or none.
        action: Option<i8>,
    },
    /// New autonomy settings (trials that allow it).
    Assist {
        /// Weight of the grid reward.
        c1: f64,
        /// Weight of the agreement reward.
        c2: f64,
        /// Whether a human action may override the agent's.
        override_enabled: bool,
        /// The override probability (0 takes the default).
        override_probability: f64,
    },
    /// Keep-alive; answered with `pong`.
    Ping,
}

/// The envelope of a browser message.
#[derive(Debug, Deserialize)]
struct Incoming {
    v: u32,
    #[serde(flatten)]
    message: serde_json::Value,
}

/// Machine-readable reasons in `error` messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// Not JSON, or not a message of this protocol.
    BadMessage,
    /// A `v` other than [`VERSION`].
    UnsupportedVersion,
    /// The message does not fit the session's state (an action before
    /// joining, a second join).
    OutOfOrder,
    /// An action for another step than the one waiting.
    WrongStep,
    /// An action was already sent for this step.
    AlreadyActed,
    /// An action index outside -1..=3.
    BadAction,
    /// The token does not open this trial's human slot.
    NotYourTrial,
    /// The trial does not exist.
    NotFound,
    /// Someone (another tab) holds the human slot now.
    Occupied,
    /// The operator's trial was opened on another page, which now holds
    /// the human slot; this session ends (a page should not rejoin).
    Replaced,
    /// The trial does not allow it (e.g. changing the autonomy settings).
    NotAllowed,
    /// The settings make no sense.
    InvalidSettings,
    /// The orchestrator could not be reached or failed.
    Unavailable,
    /// The page sent more messages than its budget; this one was dropped.
    RateLimited,
}

/// Why a browser message was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct ProtocolError {
    /// The reason.
    pub code: ErrorCode,
    /// For people.
    pub message: String,
}

impl ProtocolError {
    /// An error with a code and a message.
    pub fn new(code: ErrorCode, message: impl Into<String>) -> Self {
        Self {
            code,
            message: message.into(),
        }
    }
}

/// Parses one browser message.
///
/// # Errors
/// `bad_message` or `unsupported_version`, saying what is wrong.
pub fn parse(text: &str) -> Result<ClientMessage, ProtocolError> {
    if text.len() > MAX_MESSAGE {
        return Err(ProtocolError::new(
            ErrorCode::BadMessage,
            format!(
                "the message is {} bytes; a message is at most {MAX_MESSAGE}",
                text.len()
            ),
        ));
    }
    let incoming: Incoming = serde_json::from_str(text).map_err(|e| {
        ProtocolError::new(
            ErrorCode::BadMessage,
            format!("not a protocol message (a JSON object with \"v\" and \"type\"): {e}"),
        )
    })?;
    if incoming.v != VERSION {
        return Err(ProtocolError::new(
            ErrorCode::UnsupportedVersion,
            format!(
                "protocol version {} is not spoken here (version {VERSION} is)",
                incoming.v
            ),
        ));
    }
    serde_json::from_value(incoming.message)
        .map_err(|e| ProtocolError::new(ErrorCode::BadMessage, e.to_string()))
}

/// How a trial takes the operator's actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum Timing {
    /// A step when the operator acts (or the human timeout passes).
    Lockstep,
    /// A step every `tick_ms`, with the arrow held then (none: no action).
    Realtime {
        /// The step period.
        tick_ms: u64,
    },
}

/// What the gateway sends.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMessage {
    /// The answer to `join` or `watch`: the trial, and the world as it
    /// stands at the start.
    Welcome {
        /// `operator` or `watcher`.
        role: Role,
        /// The trial.
        trial: Box<TrialView>,
        /// The world before the first step.
        frame: Frame,
        /// How the operator's actions are taken (operators only).
        timing: Option<Timing>,
        /// The crane's geometry, to draw it from each frame's pose (none
        /// for a trial without a machine).
        crane: Option<CraneView>,
    },
    /// The state before step `step`: the trial waits for the operator.
    Observation {
        /// The step waiting for an action.
        step: u32,
        /// The world now.
        frame: Frame,
        /// The agent's action if the operator does nothing (shared trials).
        agent_action: Option<u8>,
        /// The agent's action for each key the operator may press, indexed
        /// by the action + 1 (none, left, right, front, back); empty in a
        /// trial without an agent.
        agent_responses: Vec<Option<u8>>,
        /// The operator's latent code the agent sees.
        z1: Vec<f32>,
        /// Milliseconds until no action counts as the action (`null`: the
        /// trial waits).
        timeout_ms: Option<u64>,
    },
    /// What happened at a step, and the world after it.
    Step(Box<StepView>),
    /// The autonomy settings now in force.
    Assist(AssistView),
    /// The trial ended; the socket closes after this.
    Ended {
        /// The trial with its episode metrics.
        trial: Box<TrialView>,
    },
    /// A refused message; the session goes on.
    Error {
        /// Why.
        code: ErrorCode,
        /// For people.
        message: String,
    },
    /// The answer to `ping`.
    Pong,
}

/// Who a session is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Holds the human slot.
    Operator,
    /// Follows the trial.
    Watcher,
}

#[derive(Serialize)]
struct Outgoing<'a> {
    v: u32,
    #[serde(flatten)]
    message: &'a ServerMessage,
}

impl ServerMessage {
    /// The message as JSON text.
    pub fn to_text(&self) -> String {
        serde_json::to_string(&Outgoing {
            v: VERSION,
            message: self,
        })
        .unwrap_or_else(|e| unreachable!("server messages always serialise: {e}"))
    }
}

impl From<ProtocolError> for ServerMessage {
    fn from(e: ProtocolError) -> Self {
        Self::Error {
            code: e.code,
            message: e.message,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_client_message_parses() {
        assert_eq!(
            parse(r#"{"v":1,"type":"join","trial":"t1","token":"k"}"#).unwrap(),
            ClientMessage::Join {
                trial: "t1".into(),
                token: "k".into()
            }
        );
        assert_eq!(
            parse(r#"{"v":1,"type":"action","step":3,"action":-1}"#).unwrap(),
            ClientMessage::Action {
                step: 3,
                action: -1
            }
        );
        assert_eq!(
            parse(r#"{"v":1,"type":"hold","action":null}"#).unwrap(),
            ClientMessage::Hold { action: None }
        );
        assert_eq!(
            parse(r#"{"type":"ping","v":1}"#).unwrap(),
            ClientMessage::Ping
        );
        assert!(matches!(
            parse(r#"{"v":1,"type":"assist","c1":10,"c2":5,"override_enabled":true,"override_probability":0.8}"#),
            Ok(ClientMessage::Assist { c2, .. }) if c2 == 5.0
        ));
    }

    #[test]
    fn bad_messages_say_why() {
        for (text, code) in [
            ("not json", ErrorCode::BadMessage),
            ("[1,2]", ErrorCode::BadMessage),
            (r#"{"type":"ping"}"#, ErrorCode::BadMessage),
            (r#"{"v":2,"type":"ping"}"#, ErrorCode::UnsupportedVersion),
            (r#"{"v":1,"type":"fly"}"#, ErrorCode::BadMessage),
            (r#"{"v":1,"type":"action","step":1}"#, ErrorCode::BadMessage),
            (
                r#"{"v":1,"type":"action","step":1,"action":900}"#,
                ErrorCode::BadMessage,
            ),
            (
                r#"{"v":1,"type":"join","trial":"a","token":"b","extra":1}"#,
                ErrorCode::BadMessage,
            ),
        ] {
            let err = parse(text).unwrap_err();
            assert_eq!(err.code, code, "{text}: {err}");
            assert!(!err.message.is_empty());
        }
    }

    #[test]
    fn a_message_over_the_limit_is_refused_and_one_at_it_is_read() {
        let ping = r#"{"v":1,"type":"ping"}"#;
        let at_limit = format!("{ping}{}", " ".repeat(MAX_MESSAGE - ping.len()));
        assert_eq!(parse(&at_limit).unwrap(), ClientMessage::Ping);
        let over = format!("{at_limit} ");
        let err = parse(&over).unwrap_err();
        assert_eq!(err.code, ErrorCode::BadMessage);
        assert!(err.message.contains("4097 bytes"), "{err}");
    }

    #[test]
    fn server_messages_carry_the_version_and_their_type() {
        let text = ServerMessage::Error {
            code: ErrorCode::WrongStep,
            message: "late".into(),
        }
        .to_text();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["v"], 1);
        assert_eq!(v["type"], "error");
        assert_eq!(v["code"], "wrong_step");
        let v: serde_json::Value = serde_json::from_str(&ServerMessage::Pong.to_text()).unwrap();
        assert_eq!(v, serde_json::json!({"v": 1, "type": "pong"}));
    }
}
