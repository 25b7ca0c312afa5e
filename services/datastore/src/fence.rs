//! The epoch a lease holder writes under: every recording transaction
//! checks it first (see `lease.rs`), and a refused one marks it lost.

use tokio_util::sync::CancellationToken;

use super::error::DatastoreError;

/// The lease name of a datastore's sole orchestrator (a replica's name has
/// 1–63 characters, so none is empty).
pub(crate) const SOLE: &str = "";

/// The epoch a holder writes under, and whether it is known lost.
#[derive(Debug)]
pub(super) struct Fence {
    pub(super) name: String,
    pub(super) epoch: i64,
    pub(super) lost: CancellationToken,
}

impl Fence {
    /// The refusal of a write (or renewal) under this fence; marks it lost.
    pub(super) fn refused(&self) -> DatastoreError {
        self.lost.cancel();
        DatastoreError::Fenced(self.describe())
    }

    fn describe(&self) -> String {
        let who = if self.name == SOLE {
            "the sole orchestrator".to_owned()
        } else {
            format!("replica {}", self.name)
        };
        format!("{who}, epoch {}", self.epoch)
    }
}
