//! The model registry: versioned checkpoints on disk, its gRPC service, the
//! client that follows it, and the slot a serving service loads versions into.
//!
//! A version lives in `ROOT/NAME/VERSION/` as `model.safetensors` and
//! `manifest.json`, exactly a checkpoint directory, so `Policy::load` and
//! `Cvae::load` read it directly. Versions count up from 1 per name; a
//! publication is written to a temporary directory and renamed into place, so
//! a crash never leaves a half-written version. Subscribers (the agent and
//! encoder services) hear of every new version through a broadcast channel.

mod client;
mod service;
mod slot;
mod store;

pub use client::{checkpoint_chunks, fetch, follow, publish};
pub use service::{CHUNK_BYTES, MAX_UPLOADS, RegistryService, serve};
pub use slot::{Loaded, ModelSlot, SlotError, follow_into};
pub use store::{MAX_MODEL_BYTES, Registry, RegistryError};
