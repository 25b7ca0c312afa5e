//! The datastore: every step of every recorded trial, durable.
//!
//! One implementation over sqlx's `Any` driver serves both backends, chosen
//! by the URL (only the bulk step inserts differ, `write.rs`): `sqlite://FILE` (the embedded default; opened in WAL mode, the
//! file created if missing) or `postgres://…`. The migrations in
//! `migrations/` are portable SQL and embedded in the binary. Steps are
//! written in transactions, so a crash loses at most the batch in flight.

mod error;
mod lease;
mod records;
mod replicas;
mod retry;
mod store;
mod write;

pub use error::DatastoreError;
pub use lease::{Claim, Lease};
pub use records::{StepCount, StepRow, TrialEnd, TrialFilter, TrialRow};
pub use retry::{READ_OUTAGE, retry};
pub(crate) use store::trial_from;
pub use store::{Backend, Datastore};
pub use write::Written;
pub(crate) use write::conflict_or;
