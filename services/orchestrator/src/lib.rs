//! The orchestrator: runs trials of the shared-autonomy MDP (each its own
//! task), asks the encoder and agent services over long-lived streams,
//! streams every step to watchers and the client actor, and records it in
//! the datastore (`tandem-datastore`: SQLite by default, PostgreSQL beyond
//! one machine).
//!
//! [`Trials`] is the trial lifecycle; [`OrchestratorService`] is its gRPC
//! face. Studies (`tandem-studies`) start their trials through either.

mod config;
pub mod limits;
mod mux;
mod peers;
mod replicas;
mod service;
mod status;
mod trial;
mod trials;

pub use config::{AgentConfig, HumanConfig, SpecError, TrialConfig};
pub use peers::{AgentPeer, EncoderPeer, PEER_DEADLINE, PeerError, Peers};
pub use replicas::{
    Connect, Credentials, FORWARDED, LEASE, ReplicaError, Replicas, credentials, forward, owner,
    valid_name,
};
pub use service::{OrchestratorService, trial_from_row};
pub use trials::{KEEP_ENDED, KEEP_ENDED_STEPS, StartError, Trials};
