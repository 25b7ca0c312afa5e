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
    /// This orchestrator's lease on the datastore is no longer held (it
    /// stalled past its lease and another orchestrator took its trials
    /// over): the database refused the write.
    #[error(
        "this orchestrator's lease on the datastore ({0}) was taken over; its trials are no longer its own"
    )]
    Fenced(String),
    /// Another orchestrator holds the datastore.
    #[error("{0}")]
    Held(String),
    /// Migrating the schema failed.
    #[error("migration: {0}")]
    Migration(#[from] sqlx::migrate::MigrateError),
}

impl DatastoreError {
    /// Whether the database failed rather than refused: a lost or refused
    /// connection, a server restarting or shutting down, a lock or
    /// serialisation conflict. Such a write may succeed when tried again; a
    /// refusal (a constraint, a value the database cannot store) will not.
    pub fn is_transient(&self) -> bool {
        let DatastoreError::Database(e) = self else {
            return false;
        };
        match e {
            sqlx::Error::Io(_)
            | sqlx::Error::Tls(_)
            | sqlx::Error::Protocol(_)
            | sqlx::Error::PoolTimedOut
            | sqlx::Error::WorkerCrashed => true,
            sqlx::Error::Database(db) => db.code().is_some_and(|code| {
                // PostgreSQL: connection exceptions (08…), shutdown and
                // "cannot connect now" (57P0…), serialisation failure and
                // deadlock (40001, 40P01); SQLite: BUSY (5) and LOCKED (6).
                code.starts_with("08")
                    || code.starts_with("57P0")
                    || code == "40001"
                    || code == "40P01"
                    || code == "5"
                    || code == "6"
            }),
            _ => false,
        }
    }
}
