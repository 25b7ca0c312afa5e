//! The orchestrator: trial lifecycle and the datastore. This crate holds the
//! datastore so far; the trial runner and its gRPC service build on it.

pub mod datastore;
