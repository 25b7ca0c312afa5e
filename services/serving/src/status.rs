//! This crate's errors as gRPC statuses, in one place: a service's handler
//! returns them with `?`.

use tonic::Status;

use crate::limits::LimitError;

impl From<LimitError> for Status {
    fn from(e: LimitError) -> Self {
        Status::invalid_argument(e.to_string())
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
