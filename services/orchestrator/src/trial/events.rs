//! What the client side of `JoinTrial` (the service) tells a client
//! trial's task, and where the task's frames to that client go.

use tandem_proto::v1;
use tokio::sync::mpsc;

/// Frames to a joined client actor.
pub type FrameSender = mpsc::Sender<Result<v1::JoinTrialResponse, tonic::Status>>;

/// What the client side of `JoinTrial` tells the trial task.
#[derive(Debug)]
pub enum ClientEvent {
    /// A client took the human slot.
    Joined {
        /// Its session.
        session: u64,
        /// The name it joined as.
        name: String,
        /// Where its frames go.
        frames: FrameSender,
    },
    /// The client's stream ended.
    Left {
        /// Its session.
        session: u64,
    },
    /// An action frame.
    Action {
        /// The sending session.
        session: u64,
        /// The frame.
        frame: v1::HumanActionFrame,
    },
    /// New autonomy settings (trials with `operator_assist`).
    Assist {
        /// The sending session.
        session: u64,
        /// The settings asked for.
        settings: v1::AssistSettings,
    },
}
