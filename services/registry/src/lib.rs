//! The model registry: versioned checkpoints on disk, its gRPC service, the
//! client that follows it, and the slot a serving service loads versions into.
//!
//! A version lives in `ROOT/NAME/VERSION/` as `model.safetensors` and
//! `manifest.json`, exactly a checkpoint directory, so `Policy::load` and
//! `Cvae::load` read it directly. Versions count up from 1 per name; a
//! publication is written to a temporary directory and renamed into place, so
//! a crash never leaves a half-written version.
//!
//! Each name has one live version, `NAME@live` (`ROOT/NAME/live.json`), the
//! one served; a job's model is published as a candidate and goes live only
//! if it beat the live version on the job's evaluation, or when an admin
//! promotes it (a promotion passes the same gate unless forced, and each
//! version keeps a history of who published, promoted, forced or rolled it
//! back). Subscribers (the agent, the encoder, the orchestrator's
//! surrogate) hear of each version as it goes live.

mod client;
mod error;
mod history;
mod live;
mod service;
mod slot;
mod status;
mod store;
mod upload;

pub use client::{GoLive, checkpoint_chunks, fetch, follow, publish};
pub use error::{ClientError, MAX_MODEL_BYTES, RegistryError};
pub use service::{CHUNK_BYTES, MAX_UPLOADS, RegistryService, serve};
pub use slot::{Loaded, ModelSlot, SlotError, follow_into};
pub use store::{Approval, Candidacy, Gate, Promotion, Publication, Registry, valid_name};
pub use upload::{Spooled, Upload};

/// A model label split: `name` (its live version: `None`) or `name:N`;
/// `None` for anything else (an empty name, a version that is not a number).
pub fn split_label(label: &str) -> Option<(&str, Option<u32>)> {
    match label.rsplit_once(':') {
        None if !label.is_empty() => Some((label, None)),
        Some((name, v)) if !name.is_empty() => Some((name, Some(v.parse().ok()?))),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn labels_split_into_a_name_and_a_version() {
        use super::split_label;
        assert_eq!(split_label("shared"), Some(("shared", None)));
        assert_eq!(split_label("shared:3"), Some(("shared", Some(3))));
        for bad in ["", ":3", "shared:", "shared:x", "shared:-1"] {
            assert_eq!(split_label(bad), None, "{bad:?}");
        }
    }
}
