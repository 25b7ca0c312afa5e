//! Why a trial does not start (its gRPC status in `crate::status`).

use crate::config::SpecError;
use crate::peers::PeerError;
use tandem_datastore::DatastoreError;

/// A trial that could not be started.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// The orchestrator is shutting down.
    #[error("the orchestrator is shutting down")]
    ShuttingDown,
    /// The trial needs a datastore (to record, or to replay from) and this
    /// orchestrator has none.
    #[error("{0}")]
    NoDatastore(&'static str),
    /// The specification makes no sense.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// The trial needs the surrogate optimum (a Stage I policy for its
    /// grid), and none is loaded.
    #[error("{0}")]
    NoSurrogate(&'static str),
    /// The exact planner cannot solve the layout.
    #[error("the planner cannot solve this layout: {0}")]
    Unsolvable(String),
    /// The planner's task failed.
    #[error("planner: {0}")]
    Planner(String),
    /// Writing the trial's row, or reading the trials a replay plays.
    #[error(transparent)]
    Datastore(#[from] DatastoreError),
    /// The agent (or the encoder) resolving the model version failed or
    /// refused it.
    #[error(transparent)]
    Peer(#[from] PeerError),
}
