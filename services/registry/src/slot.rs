//! The model a service serves now, swapped without stopping requests, and
//! versions pinned by name for the trials that asked for them.
//!
//! One slot serves the agent's policy, the encoder's cVAE and the
//! orchestrator's surrogate. Readers are on every request path, so the current
//! model sits in an [`ArcSwapOption`]: a read is a few atomics, never a lock,
//! and a swap does not wait for requests holding the old model.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, RwLock};

use arc_swap::ArcSwapOption;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_serving::auth::AuthChannel;

use crate::client::follow;
use crate::error::ClientError;

/// A model loaded from the registry, with the version it was published as.
#[derive(Debug)]
pub struct Loaded<M> {
    /// `name:version`, e.g. `shared:3`.
    pub version: String,
    /// The model.
    pub model: M,
}

/// Why a slot cannot hand out a model.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SlotError {
    /// Nothing has been loaded yet.
    #[error("no model is loaded yet")]
    Empty,
    /// A request named a version that is neither current nor pinned.
    #[error("model version {0:?} is not loaded: call Prepare first")]
    NotPrepared(String),
}

/// The current model and the pinned ones.
#[derive(Debug)]
pub struct ModelSlot<M> {
    current: ArcSwapOption<Loaded<M>>,
    pinned: RwLock<HashMap<String, Arc<Loaded<M>>>>,
}

impl<M> Default for ModelSlot<M> {
    fn default() -> Self {
        Self {
            current: ArcSwapOption::empty(),
            pinned: RwLock::default(),
        }
    }
}

impl<M> ModelSlot<M> {
    /// The model now.
    ///
    /// # Errors
    /// [`SlotError::Empty`] before the first [`ModelSlot::set`].
    pub fn get(&self) -> Result<Arc<Loaded<M>>, SlotError> {
        self.current.load_full().ok_or(SlotError::Empty)
    }

    /// `version` (`name:version`), or the current model when it is empty.
    ///
    /// # Errors
    /// [`SlotError::Empty`] before the first load, or
    /// [`SlotError::NotPrepared`] for a version nobody pinned.
    pub fn get_version(&self, version: &str) -> Result<Arc<Loaded<M>>, SlotError> {
        if version.is_empty() {
            return self.get();
        }
        if let Ok(current) = self.get()
            && current.version == version
        {
            return Ok(current);
        }
        self.pinned
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .get(version)
            .cloned()
            .ok_or_else(|| SlotError::NotPrepared(version.to_owned()))
    }

    /// Keeps `model` loaded for requests that name its version.
    pub fn pin(&self, model: Loaded<M>) -> Arc<Loaded<M>> {
        let model = Arc::new(model);
        self.pinned
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(model.version.clone(), Arc::clone(&model));
        model
    }

    /// Serves `model` from now on.
    pub fn set(&self, model: Loaded<M>) {
        tracing::info!(version = %model.version, "serving a new model version");
        self.current.store(Some(Arc::new(model)));
    }
}

/// Watches the registry for `name` and serves each version as it arrives
/// (the current one first), loaded by `load` from its fetched directory. A
/// version that fails to load is logged and skipped; the previous one stays.
///
/// # Errors
/// What ended the watch.
pub async fn follow_into<M, E: std::fmt::Display>(
    client: ModelRegistryClient<AuthChannel>,
    name: String,
    cache: PathBuf,
    slot: Arc<ModelSlot<M>>,
    load: impl Fn(&Path) -> Result<M, E>,
) -> Result<(), ClientError> {
    follow(client, name, cache, |dir, version| {
        let label = format!("{}:{}", version.name, version.version);
        match load(&dir) {
            Ok(model) => slot.set(Loaded {
                version: label,
                model,
            }),
            Err(e) => tracing::warn!(error = %e, version = %label, "skipping a version that does not load"),
        }
    })
    .await
}

#[cfg(test)]
mod tests {
    use super::*;

    fn loaded(version: &str, model: u32) -> Loaded<u32> {
        Loaded {
            version: version.to_owned(),
            model,
        }
    }

    #[test]
    fn current_and_pinned_versions_are_served_by_name() {
        let slot = ModelSlot::default();
        assert_eq!(slot.get().unwrap_err(), SlotError::Empty);
        assert_eq!(slot.get_version("").unwrap_err(), SlotError::Empty);
        slot.set(loaded("m:1", 1));
        slot.pin(loaded("m:7", 7));
        assert_eq!(slot.get_version("").unwrap().model, 1);
        assert_eq!(slot.get_version("m:1").unwrap().model, 1);
        assert_eq!(slot.get_version("m:7").unwrap().model, 7);
        assert_eq!(
            slot.get_version("m:2").unwrap_err(),
            SlotError::NotPrepared("m:2".to_owned())
        );
    }

    #[test]
    fn a_swap_leaves_readers_of_the_old_model_their_copy() {
        let slot = ModelSlot::default();
        slot.set(loaded("m:1", 1));
        let held = slot.get().unwrap();
        slot.set(loaded("m:2", 2));
        assert_eq!((held.version.as_str(), held.model), ("m:1", 1));
        assert_eq!(slot.get().unwrap().model, 2);
        // The old current version is no longer served by name once replaced.
        assert!(slot.get_version("m:1").is_err());
    }
}
