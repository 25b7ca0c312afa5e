//! The orchestrator's side of a session: its trial at the start, and its
//! errors and actions in the page's terms.

use tandem_proto::v1;
use tandem_serving::auth::AuthChannel;
use tonic::Code;

use crate::protocol::{ErrorCode, ProtocolError};
use crate::view::Board;

/// The orchestrator's refusal `s`, as the page's error.
pub(super) fn from_status(s: &tonic::Status) -> ProtocolError {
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
pub(super) fn from_frame(e: &v1::ErrorFrame) -> ProtocolError {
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

/// The wire action of a page action index (-1 none, 0..=3).
pub(super) fn wire_action(index: i8) -> Result<v1::Action, ProtocolError> {
    tandem_proto::action_from_index(i64::from(index)).map_err(|other| {
        ProtocolError::new(
            ErrorCode::BadAction,
            format!("action {other} is not one (0 left, 1 right, 2 front, 3 back, -1 none)"),
        )
    })
}

/// A trial and its board at the start.
pub(super) async fn load(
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
