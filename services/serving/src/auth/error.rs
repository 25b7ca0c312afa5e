//! Why a token file or a token cannot be used.

/// Why a token file or a token could not be used.
#[derive(Debug, thiserror::Error)]
pub enum AuthError {
    /// The file cannot be read or written.
    #[error("token file {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// The file is not a token file.
    #[error("token file {path} is not valid: {reason}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// A role that does not exist.
    #[error("no role {0:?} (operator, researcher or admin)")]
    Role(String),
    /// A name already in the file.
    #[error("a token named {0:?} exists; remove it first")]
    Taken(String),
    /// A token that cannot go in a header.
    #[error("the token is not a valid header value")]
    Header,
}
