//! The orchestrator's errors as gRPC statuses, in one place: the service
//! and the trial task return them with `?`.

use tonic::Status;

use tandem_datastore::LEASE_LOST;

use crate::config::SpecError;
use crate::peers::PeerError;
use crate::replicas::ReplicaError;
use crate::trial::JoinRefused;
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
            StartError::Peer(e) => e.into(),
            StartError::ShuttingDown | StartError::NoSurrogate(_) => Status::unavailable(message),
            StartError::NoDatastore(_) => Status::failed_precondition(message),
            StartError::Unsolvable(_) => Status::invalid_argument(message),
            StartError::Planner(_) => Status::internal(message),
        }
    }
}

impl From<PeerError> for Status {
    fn from(e: PeerError) -> Self {
        let message = e.to_string();
        match e {
            PeerError::Answer(status) => status,
            PeerError::Refused { code, .. } => Status::new(code, message),
            PeerError::Absent(_) | PeerError::Stream(_) | PeerError::Repinned(_) => {
                Status::unavailable(message)
            }
            PeerError::Timeout { .. } => Status::deadline_exceeded(message),
            PeerError::Misfit(_) => Status::invalid_argument(message),
            PeerError::Malformed(_) => Status::internal(message),
        }
    }
}

impl From<ReplicaError> for Status {
    fn from(e: ReplicaError) -> Self {
        match e {
            ReplicaError::Datastore(e) => e.into(),
            ReplicaError::Unreachable => Status::unavailable(e.to_string()),
        }
    }
}

/// Why trial `trial` refused a client's join, as the client is told.
pub(crate) fn join_refused(refused: JoinRefused, trial: &str) -> Status {
    match refused {
        JoinRefused::NotAClientTrial => {
            Status::failed_precondition(format!("trial {trial} has no client human to join as"))
        }
        JoinRefused::Occupied => Status::already_exists(format!(
            "another client holds the human slot of trial {trial}"
        )),
        JoinRefused::Ended => Status::failed_precondition(format!("trial {trial} has ended")),
    }
}

/// What a joined client is told when this orchestrator lost its lease on
/// the trial (another replica took it over).
pub(crate) fn lease_lost() -> Status {
    Status::aborted(LEASE_LOST)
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
            code(StartError::Peer(PeerError::Answer(Status::not_found(
                "no shared:9"
            )))),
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

    #[test]
    fn each_peer_failure_has_its_code() {
        let code = |e: PeerError| Status::from(e).code();
        assert_eq!(
            code(PeerError::Absent("no agent service")),
            Code::Unavailable
        );
        assert_eq!(
            code(PeerError::Stream("agent: reset".into())),
            Code::Unavailable
        );
        assert_eq!(
            code(PeerError::Repinned("shared:2".into())),
            Code::Unavailable
        );
        let timeout = PeerError::Timeout {
            peer: "agent",
            within: std::time::Duration::from_secs(1),
        };
        assert_eq!(code(timeout), Code::DeadlineExceeded);
        assert_eq!(
            code(PeerError::Misfit("grid".into())),
            Code::InvalidArgument
        );
        assert_eq!(code(PeerError::Malformed("z1".into())), Code::Internal);
        let refused = PeerError::Refused {
            code: Code::PermissionDenied,
            message: "agent: needs researcher".into(),
        };
        let status = Status::from(refused);
        assert_eq!(status.code(), Code::PermissionDenied);
        assert_eq!(status.message(), "agent: needs researcher");
        assert_eq!(lease_lost().code(), Code::Aborted);
    }

    #[test]
    fn only_a_peer_out_of_reach_counts_as_unreachable() {
        let reachable = [
            PeerError::Misfit("grid".into()),
            PeerError::Malformed("z1".into()),
            PeerError::Refused {
                code: Code::Unauthenticated,
                message: "no token".into(),
            },
            PeerError::Answer(Status::failed_precondition("not prepared")),
            PeerError::Answer(Status::invalid_argument("features")),
        ];
        for e in reachable {
            assert!(!e.unreachable(), "{e:?}");
        }
        let out_of_reach = [
            PeerError::Absent("no encoder service"),
            PeerError::Stream("the agent closed the stream".into()),
            PeerError::Repinned("shared:1".into()),
            PeerError::Timeout {
                peer: "encoder",
                within: std::time::Duration::from_millis(5),
            },
            PeerError::Answer(Status::unavailable("restarting")),
            PeerError::Answer(Status::deadline_exceeded("slow")),
        ];
        for e in out_of_reach {
            assert!(e.unreachable(), "{e:?}");
        }
    }
}
