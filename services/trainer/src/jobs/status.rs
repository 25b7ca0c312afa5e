//! The jobs' errors as gRPC statuses, in one place: the trainer's service
//! returns them with `?`.

use tonic::Status;

use super::request::RequestError;

impl From<RequestError> for Status {
    fn from(e: RequestError) -> Self {
        // A request that cannot run is the caller's to mend.
        Status::invalid_argument(e.to_string())
    }
}
