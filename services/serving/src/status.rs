//! This crate's errors as gRPC statuses, in one place: a service's handler
//! returns them with `?`.

use tonic::Status;

use crate::auth::Denied;
use crate::limits::LimitError;

impl From<LimitError> for Status {
    fn from(e: LimitError) -> Self {
        Status::invalid_argument(e.to_string())
    }
}

impl From<Denied> for Status {
    fn from(e: Denied) -> Self {
        if e.unauthenticated() {
            Status::unauthenticated(e.to_string())
        } else {
            Status::permission_denied(e.to_string())
        }
    }
}

/// The status of a batch answer's `error` and `code` (a code of 0, from a
/// peer that sends none, is INVALID_ARGUMENT).
pub fn answer_status(code: i32, message: &str) -> Status {
    match tonic::Code::from_i32(code) {
        tonic::Code::Ok => Status::invalid_argument(message.to_owned()),
        code => Status::new(code, message.to_owned()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_past_a_limit_is_an_invalid_argument_saying_so() {
        let s = Status::from(LimitError::PageToken);
        assert_eq!(s.code(), tonic::Code::InvalidArgument);
        assert_eq!(s.message(), "page_token is not one this service gave");
    }
}
