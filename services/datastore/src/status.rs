//! The datastore's errors as gRPC statuses, for every service that serves
//! from it: what a caller may act on is said, the database's own text
//! (SQL, constraint names) stays in the log.

use tonic::Status;

use crate::DatastoreError;

/// What a client actor of a trial whose orchestrator lost its lease is
/// told, and the error its trial ends with.
pub const LEASE_LOST: &str = "this orchestrator lost its lease on the datastore (it stalled past the lease, and another orchestrator marked its trials interrupted); the trial cannot go on: start a new one";

impl From<DatastoreError> for Status {
    fn from(e: DatastoreError) -> Self {
        match e {
            DatastoreError::UnknownTrial(_) => Status::not_found(e.to_string()),
            // The database's own text (SQL, constraint names) stays in the log.
            DatastoreError::Conflict(_) => {
                tracing::warn!(error = %e, "datastore conflict");
                Status::already_exists("the record conflicts with one already stored")
            }
            DatastoreError::UnsupportedUrl(_) => Status::invalid_argument(e.to_string()),
            DatastoreError::Stopped => Status::unavailable(e.to_string()),
            DatastoreError::Fenced(_) => Status::aborted(LEASE_LOST),
            _ => {
                tracing::error!(error = %e, "datastore");
                Status::internal("the datastore failed (see the orchestrator's log)")
            }
        }
    }
}
