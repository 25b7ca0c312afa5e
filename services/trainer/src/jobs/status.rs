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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_request_is_an_invalid_argument_with_its_reason() {
        let status = Status::from(RequestError::Invalid(
            "steps must be between 1 and 9".into(),
        ));
        assert_eq!(status.code(), tonic::Code::InvalidArgument);
        assert_eq!(status.message(), "steps must be between 1 and 9");
    }
}
