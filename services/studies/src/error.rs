//! What goes wrong in a study's own rules and in its export, apart from
//! gRPC: `status.rs` says which status each is.

use tandem_datastore::DatastoreError;

/// A study definition, or a participant's answers, break a rule; the
/// message names the field or the item first.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Invalid(pub(crate) String);

impl Invalid {
    /// `what` (a field, an item) and why it is refused.
    pub(crate) fn new(what: impl std::fmt::Display, why: impl std::fmt::Display) -> Self {
        Self(format!("{what}: {why}"))
    }
}

/// Why an export stopped before its last file.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Reading the study's tables failed.
    #[error(transparent)]
    Datastore(#[from] DatastoreError),
    /// A row could not be written as CSV or JSON.
    #[error("encoding the export: {0}")]
    Encode(String),
    /// Whoever asked for the export stopped reading it.
    #[error("the export's reader went away")]
    ReaderGone,
}
