//! The orchestrator's errors as gRPC statuses, in one place: the service
//! and the trial task return them with `?`.

use tonic::Status;

use crate::config::SpecError;
use crate::trials::StartError;

impl From<SpecError> for Status {
    fn from(e: SpecError) -> Self {
        // Every refused specification is the caller's to mend.
        Status::invalid_argument(e.to_string())
    }
}

impl From<StartError> for Status {
    fn from(e: StartError) -> Self {
        let message = e.to_string();
        match e {
            StartError::Spec(e) => e.into(),
            StartError::Datastore(e) => e.into(),
            StartError::Peer(status) => status,
            StartError::ShuttingDown | StartError::NoSurrogate(_) => Status::unavailable(message),
            StartError::NoDatastore(_) => Status::failed_precondition(message),
            StartError::Unsolvable(_) => Status::invalid_argument(message),
            StartError::Planner(_) => Status::internal(message),
        }
    }
}

#[cfg(test)]
mod tests {
    use tonic::Code;

    use super::*;

    #[test]
    fn each_reason_a_trial_does_not_start_has_its_code() {
        let code = |e: StartError| Status::from(e).code();
        assert_eq!(code(StartError::ShuttingDown), Code::Unavailable);
        assert_eq!(
            code(StartError::NoSurrogate("none loaded")),
            Code::Unavailable
        );
        assert_eq!(
            code(StartError::NoDatastore("none")),
            Code::FailedPrecondition
        );
        assert_eq!(
            code(StartError::Spec(SpecError::NoActor)),
            Code::InvalidArgument
        );
        assert_eq!(
            code(StartError::Unsolvable("too big".into())),
            Code::InvalidArgument
        );
        assert_eq!(code(StartError::Planner("panicked".into())), Code::Internal);
        // A peer's answer and the datastore's keep their own codes.
        assert_eq!(
            code(StartError::Peer(Status::not_found("no shared:9"))),
            Code::NotFound
        );
        let unknown = tandem_datastore::DatastoreError::UnknownTrial("t".into());
        assert_eq!(
            code(StartError::Datastore(unknown)),
            Status::from(tandem_datastore::DatastoreError::UnknownTrial("t".into())).code()
        );
        // The message is the reason, unchanged.
        let s = Status::from(StartError::Spec(SpecError::Fallback(9)));
        assert_eq!(
            s.message(),
            "fallback 9 is not a fallback (1 human, 2 hold, 3 planner)"
        );
    }
}
