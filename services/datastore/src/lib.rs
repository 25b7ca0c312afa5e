//! The datastore: every step of every recorded trial, durable, and what the
//! orchestrators sharing it know of each other (their leases).
//!
//! One implementation over sqlx's `Any` driver serves both backends, chosen
//! by the URL (only the bulk step inserts differ, `write.rs`):
//! `sqlite://FILE` (the embedded default; opened in WAL mode, the file
//! created if missing) or `postgres://…`. The migrations in `migrations/`
//! are portable SQL, one sqlx ledger per database, embedded in the binary.
//! Steps are written in transactions, so a crash loses at most the batch
//! in flight.
//!
//! [`Datastore`] is the store; [`Recorder`] batches a trial runner's writes
//! into it; [`Lease`] is an orchestrator's claim on it, which fences every
//! write; [`DatastoreService`] is its gRPC face (`tandem.v1.Datastore`).

mod error;
mod fence;
mod interrupt;
mod lease;
mod recorder;
mod records;
mod replicas;
mod retry;
mod rows;
mod service;
mod status;
mod store;
pub mod study;
mod wire;
mod write;

pub use error::DatastoreError;
pub use lease::{Claim, Lease};
pub use recorder::{Record, Recorder};
pub use records::{StepCount, StepRow, TrialEnd, TrialFilter, TrialRow};
pub use retry::{READ_OUTAGE, retry};
pub(crate) use rows::trial_from;
pub use service::{DatastoreService, recorded_trial};
pub use status::LEASE_LOST;
pub use store::{Backend, Datastore};
pub use wire::{now_us, step_to_wire};
pub use write::Written;
pub(crate) use write::conflict_or;
