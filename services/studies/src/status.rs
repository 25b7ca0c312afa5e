//! The studies' errors as gRPC statuses, in one place: the service returns
//! them with `?`.

use tonic::Status;

use crate::error::{ExportError, Invalid};

impl From<Invalid> for Status {
    fn from(e: Invalid) -> Self {
        // A refused definition or answer is the caller's to mend.
        Status::invalid_argument(e.to_string())
    }
}

impl From<ExportError> for Status {
    fn from(e: ExportError) -> Self {
        let message = e.to_string();
        match e {
            ExportError::Datastore(e) => e.into(),
            ExportError::Encode(_) => Status::internal(message),
            ExportError::ReaderGone => Status::cancelled(message),
        }
    }
}

#[cfg(test)]
mod tests {
    use tandem_datastore::DatastoreError;
    use tonic::Code;

    use super::*;

    #[test]
    fn each_study_error_has_its_code_and_keeps_its_message() {
        let invalid = Status::from(Invalid::new("blocks[0]", "episodes: 1 to 200"));
        assert_eq!(invalid.code(), Code::InvalidArgument);
        assert_eq!(invalid.message(), "blocks[0]: episodes: 1 to 200");
        let code = |e: ExportError| Status::from(e).code();
        assert_eq!(code(ExportError::Encode("x".into())), Code::Internal);
        assert_eq!(code(ExportError::ReaderGone), Code::Cancelled);
        // The datastore's error keeps the datastore's own code.
        assert_eq!(
            code(ExportError::Datastore(DatastoreError::UnknownTrial(
                "t".into()
            ))),
            Code::NotFound
        );
    }
}
