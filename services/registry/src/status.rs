//! The registry's errors as gRPC statuses, in one place: its service and
//! the services that fetch from it return them with `?`.

use tonic::Status;

use crate::error::{ClientError, RegistryError};

impl From<RegistryError> for Status {
    fn from(e: RegistryError) -> Self {
        match &e {
            RegistryError::InvalidName(_) | RegistryError::InvalidModel(_) => {
                Status::invalid_argument(e.to_string())
            }
            RegistryError::TooLarge => Status::resource_exhausted(e.to_string()),
            RegistryError::NotFound { .. } => Status::not_found(e.to_string()),
            RegistryError::NoEarlierVersion { .. }
            | RegistryError::OtherKind { .. }
            | RegistryError::Refused { .. } => Status::failed_precondition(e.to_string()),
            RegistryError::Moved { .. } => Status::aborted(e.to_string()),
            RegistryError::Io { .. } => {
                tracing::error!(error = %e, "registry I/O");
                Status::internal("the registry could not access its files")
            }
        }
    }
}

impl From<ClientError> for Status {
    fn from(e: ClientError) -> Self {
        let message = e.to_string();
        match e {
            ClientError::Registry(status) => status,
            ClientError::Checkpoint { .. } => Status::invalid_argument(message),
            ClientError::NoHeader => Status::data_loss(message),
            ClientError::Cache { .. } => Status::internal(message),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use tonic::Code;

    use super::*;

    fn io() -> std::io::Error {
        std::io::Error::new(std::io::ErrorKind::PermissionDenied, "denied")
    }

    #[test]
    fn each_client_error_has_its_code() {
        let code = |e: ClientError| Status::from(e).code();
        let dir = PathBuf::from("ckpt");
        assert_eq!(
            code(ClientError::Checkpoint { dir, source: io() }),
            Code::InvalidArgument
        );
        assert_eq!(code(ClientError::NoHeader), Code::DataLoss);
        let label = "shared:3".to_owned();
        assert_eq!(
            code(ClientError::Cache {
                label,
                source: io()
            }),
            Code::Internal
        );
        // The registry's own answer is passed on as it came.
        let refused = Status::not_found("no model \"x\" version 2");
        assert_eq!(
            Status::from(ClientError::Registry(refused.clone())).message(),
            refused.message()
        );
        assert_eq!(code(ClientError::Registry(refused)), Code::NotFound);
    }

    #[test]
    fn the_registrys_storage_failures_withhold_its_paths() {
        let e = RegistryError::Io {
            path: PathBuf::from("/srv/secret/registry"),
            source: io(),
        };
        let status = Status::from(e);
        assert_eq!(status.code(), Code::Internal);
        assert!(
            !status.message().contains("/srv/secret"),
            "{}",
            status.message()
        );
    }
}
