//! The policy being served, swappable while requests are in flight.

use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, RwLock};

use tandem_models::fused::Tape;
use tandem_models::{ModelError, Policy, argmax};
use tandem_proto::v1::ModelInfo;
use tandem_proto::wire::grid_to_wire;

/// Why the agent cannot answer.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// No model has been loaded yet.
    #[error("no model is loaded yet")]
    NoModel,
    /// The model could not be loaded.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A request named a version that was not prepared.
    #[error("model version {0:?} is not loaded: call Prepare first")]
    NotPrepared(String),
}

/// A loaded policy version.
#[derive(Debug)]
pub struct LoadedModel {
    /// `name:version`, e.g. `shared:3`.
    pub version: String,
    /// The policy.
    pub policy: Policy,
}

impl LoadedModel {
    /// Loads a checkpoint directory as `version`.
    ///
    /// # Errors
    /// [`AgentError::Model`] if it is not a loadable policy.
    pub fn load(dir: &Path, version: String) -> Result<Self, AgentError> {
        Ok(Self {
            version,
            policy: Policy::load(dir)?,
        })
    }

    /// Input length the policy reads.
    pub fn input_len(&self) -> usize {
        self.policy.net().spec().inputs
    }

    /// Greedy actions and log-probabilities for `batch` feature rows.
    pub fn decide(
        &self,
        features: &[f32],
        batch: usize,
        tape: &mut Tape,
    ) -> Vec<(usize, [f32; 4])> {
        let net = self.policy.net();
        let logits = net.actor().forward(net.params(), features, batch, tape);
        logits
            .chunks_exact(4)
            .map(|row| {
                let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let log_sum = row.iter().map(|&z| (z - max).exp()).sum::<f32>().ln() + max;
                (
                    argmax(row),
                    [
                        row[0] - log_sum,
                        row[1] - log_sum,
                        row[2] - log_sum,
                        row[3] - log_sum,
                    ],
                )
            })
            .collect()
    }

    /// The model's description for `Info`.
    pub fn info(&self) -> ModelInfo {
        let m = self.policy.manifest();
        ModelInfo {
            version: self.version.clone(),
            kind: "policy".to_owned(),
            input_len: self.input_len() as u32,
            grid: Some(grid_to_wire(&m.features.grid)),
        }
    }
}

/// The current model, and versions pinned by trials; replacing the current
/// one does not disturb requests holding the old one.
#[derive(Debug, Default)]
pub struct ModelSlot {
    current: RwLock<Option<Arc<LoadedModel>>>,
    pinned: RwLock<HashMap<String, Arc<LoadedModel>>>,
}

impl ModelSlot {
    /// The model now.
    ///
    /// # Errors
    /// [`AgentError::NoModel`] before the first load.
    pub fn get(&self) -> Result<Arc<LoadedModel>, AgentError> {
        self.current
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
            .ok_or(AgentError::NoModel)
    }

    /// `version` (`name:version`), or the current model when it is empty.
    ///
    /// # Errors
    /// [`AgentError::NoModel`] before the first load, or
    /// [`AgentError::NotPrepared`] for a version nobody prepared.
    pub fn get_version(&self, version: &str) -> Result<Arc<LoadedModel>, AgentError> {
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
            .ok_or_else(|| AgentError::NotPrepared(version.to_owned()))
    }

    /// Keeps `model` loaded for requests that name its version.
    pub fn pin(&self, model: LoadedModel) -> Arc<LoadedModel> {
        let model = Arc::new(model);
        self.pinned
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(model.version.clone(), Arc::clone(&model));
        model
    }

    /// Swaps in a new model.
    pub fn set(&self, model: LoadedModel) {
        tracing::info!(version = %model.version, "serving a new model version");
        *self.current.write().unwrap_or_else(|e| e.into_inner()) = Some(Arc::new(model));
    }
}
