//! Datastore errors.

/// Why a datastore operation failed.
#[derive(Debug, thiserror::Error)]
pub enum DatastoreError {
    /// The URL names no supported database.
    #[error("unsupported datastore URL {0:?}: use sqlite://FILE or postgres://…")]
    UnsupportedUrl(String),
    /// A write conflicts with what is stored (e.g. a step recorded twice).
    #[error("conflict: {0}")]
    Conflict(String),
    /// No such trial.
    #[error("no trial {0:?}")]
    UnknownTrial(String),
    /// A stored value could not be decoded.
    #[error("corrupt record: {0}")]
    Corrupt(String),
    /// The database failed.
    #[error("database: {0}")]
    Database(#[from] sqlx::Error),
    /// The datastore writer has stopped (the service is shutting down).
    #[error("the datastore writer has stopped")]
    Stopped,
    /// Migrating the schema failed.
    #[error("migration: {0}")]
    Migration(#[from] sqlx::migrate::MigrateError),
}
