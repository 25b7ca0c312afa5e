//! Why a job failed. The message is what the job's watchers see, so it says
//! what went wrong without this machine's details (file paths, library
//! internals); those stay in the source chain, which the trainer logs.

use tandem_models::ModelError;
use tandem_registry::RegistryError;
use tonic::Status;

use crate::cvae::CvaeError;
use crate::humans::PoolError;
use crate::pipeline::StageError;

/// A job's failure.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// A call to the platform (the orchestrator, the datastore) was
    /// refused or failed: the status's message.
    #[error("{}", .0.message())]
    Platform(#[from] Status),
    /// What the job needs is not there or not usable: an input model, the
    /// orchestrator, recorded trials to learn from.
    #[error("{0}")]
    Input(String),
    /// A trial the job ran stopped streaming before it ended.
    #[error("trial {0} ended without its metrics")]
    Unfinished(String),
    /// A model did not load or save.
    #[error("a model could not be loaded or saved")]
    Model(#[from] ModelError),
    /// The recorded trials do not make a cVAE training set, or training failed.
    #[error("{0}")]
    Cvae(#[from] CvaeError),
    /// The training humans cannot be built.
    #[error("{0}")]
    Humans(#[from] PoolError),
    /// The registry refused the trained model (a bad `publish_as`, …).
    #[error("publishing the model: {}", public(.0))]
    Publish(#[from] RegistryError),
    /// The trainer's scratch space failed.
    #[error("the trainer's scratch space failed")]
    Scratch(#[from] std::io::Error),
    /// The job's settings could not be written into the model's manifest.
    #[error("the job's settings could not be recorded")]
    Settings(#[from] serde_json::Error),
    /// A bug: the job's code panicked.
    #[error("the job panicked: {0}")]
    Panicked(String),
    /// The training thread ended without a result (the runtime shut down).
    #[error("the training thread was stopped")]
    Stopped,
    /// The jobs' journal could not be read or written.
    #[error("the jobs' journal: {0}")]
    Journal(String),
}

impl From<StageError> for JobError {
    fn from(e: StageError) -> Self {
        match e {
            StageError::Model(e) => Self::Model(e),
            StageError::Cvae(e) => Self::Cvae(e),
            StageError::Humans(e) => Self::Humans(e),
            StageError::Settings(e) => Self::Settings(e),
            StageError::PretrainManifest(e) => {
                Self::Input(format!("the pretrain model's manifest: {e}"))
            }
        }
    }
}

/// A registry error as a client may read it: its storage's paths withheld.
fn public(e: &RegistryError) -> String {
    match e {
        RegistryError::Io { .. } => "the registry's storage failed".to_owned(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;

    #[test]
    fn messages_withhold_this_machines_paths() {
        let io = || std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        let model = JobError::from(ModelError::Io {
            path: PathBuf::from("/srv/secret/model.safetensors"),
            source: io(),
        });
        let registry = JobError::from(RegistryError::Io {
            path: PathBuf::from("/srv/secret/registry"),
            source: io(),
        });
        for e in [model, registry] {
            assert!(!e.to_string().contains("/srv/secret"), "{e}");
            // The chain the log gets still has the path.
            assert!(format!("{e:?}").contains("/srv/secret"), "{e:?}");
        }
        let refused = JobError::from(RegistryError::InvalidName("Bad Name".to_owned()));
        assert!(refused.to_string().contains("Bad Name"), "{refused}");
    }
}
