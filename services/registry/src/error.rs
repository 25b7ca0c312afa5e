//! Why a registry operation fails, here or from another process, and the
//! size limit it checks.

use std::path::PathBuf;

/// The largest weights file accepted (the shipped models are under 100 kB).
pub const MAX_MODEL_BYTES: usize = 256 << 20;

/// Why a registry operation failed.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// Names are lowercase letters, digits, `-` and `_`, 1 to 64 long.
    #[error("invalid model name {0:?}: use 1-64 of a-z, 0-9, '-', '_'")]
    InvalidName(String),
    /// The manifest or the weights are not a Tandem checkpoint.
    #[error("invalid model: {0}")]
    InvalidModel(String),
    /// More bytes than [`MAX_MODEL_BYTES`].
    #[error("the model is larger than {} bytes", MAX_MODEL_BYTES)]
    TooLarge,
    /// No such name or version.
    #[error("no model {name:?} version {version}")]
    NotFound {
        /// The name asked for.
        name: String,
        /// The version asked for (0: the live one).
        version: u32,
    },
    /// A rollback of a name with nothing live before the current version.
    #[error("{name}@live has no earlier version to roll back to (it is {name}:{version})")]
    NoEarlierVersion {
        /// The name.
        name: String,
        /// Its live version.
        version: u32,
    },
    /// A version of another kind of model than its name holds (a cVAE
    /// published as `shared`), which the services loading the name would
    /// skip.
    #[error("{name} holds another kind of model: {why}")]
    OtherKind {
        /// The name.
        name: String,
        /// What differs from the name's live version.
        why: String,
    },
    /// A promotion the gate refused: the version did not beat the live one
    /// (or could not be compared with it).
    #[error(
        "{name}:{version} was not promoted: {verdict}; force the promotion to make it live anyway"
    )]
    Refused {
        /// The name.
        name: String,
        /// The version refused.
        version: u32,
        /// The gate's verdict.
        verdict: String,
    },
    /// The live version moved while the gate compared against it.
    #[error(
        "{name}@live moved to {name}:{live} while the gate compared against {name}:{compared}; promote again"
    )]
    Moved {
        /// The name.
        name: String,
        /// The version live now.
        live: u32,
        /// The version the gate compared with.
        compared: u32,
    },
    /// Reading or writing files failed.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

/// Why a call to a registry in another process failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The checkpoint directory to publish cannot be read.
    #[error("cannot read the checkpoint in {}: {source}", dir.display())]
    Checkpoint {
        /// The directory.
        dir: PathBuf,
        /// What reading it said.
        source: std::io::Error,
    },
    /// The registry refused the call or could not be reached: its status.
    #[error(transparent)]
    Registry(#[from] tonic::Status),
    /// A model's stream ended without its header.
    #[error("the registry sent no header")]
    NoHeader,
    /// A fetched version could not be written into the local cache.
    #[error("caching {label} failed: {source}")]
    Cache {
        /// The version, `name:version`.
        label: String,
        /// What writing said.
        source: std::io::Error,
    },
}
