//! Why a call to a peer (the agent, the encoder) failed; `crate::status`
//! says which gRPC status each is.

use std::time::Duration;

use tonic::{Code, Status};

/// A failed call to a peer.
#[derive(Debug, Clone, thiserror::Error)]
pub enum PeerError {
    /// This orchestrator has no such peer.
    #[error("{0}")]
    Absent(&'static str),
    /// The peer did not answer in time.
    #[error("the {peer} did not answer within {within:?}")]
    Timeout {
        /// The peer.
        peer: &'static str,
        /// How long it had.
        within: Duration,
    },
    /// The shared stream to the peer is closed, broke or could not be
    /// opened; a call on a fresh one may get through.
    #[error("{0}")]
    Stream(String),
    /// The peer refused this orchestrator (no token, or the wrong one): no
    /// retry mends it.
    #[error("{message}")]
    Refused {
        /// UNAUTHENTICATED or PERMISSION_DENIED.
        code: Code,
        /// The peer and what it said.
        message: String,
    },
    /// The agent no longer held a trial's pinned version and has been asked
    /// to load it again: the call may be tried again.
    #[error("the agent prepared {0} again")]
    Repinned(String),
    /// The model the agent serves does not fit the trial.
    #[error("{0}")]
    Misfit(String),
    /// The peer's answer is not well formed.
    #[error("{0}")]
    Malformed(String),
    /// The peer answered with an error: its code and message.
    #[error("{}", .0.message())]
    Answer(#[from] Status),
}

impl PeerError {
    /// Whether the peer could not be reached (no stream, a broken one, no
    /// answer in time), not that it answered with a refusal: a step then
    /// goes on degraded, and a retry may get through.
    pub fn unreachable(&self) -> bool {
        match self {
            Self::Absent(_) | Self::Timeout { .. } | Self::Stream(_) | Self::Repinned(_) => true,
            Self::Answer(status) => matches!(
                status.code(),
                Code::Unavailable | Code::DeadlineExceeded | Code::Cancelled | Code::Unknown
            ),
            Self::Refused { .. } | Self::Misfit(_) | Self::Malformed(_) => false,
        }
    }
}
