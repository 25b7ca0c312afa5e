//! The policy being served: the registry's [`ModelSlot`] holding [`Policy`]
//! versions, and what the agent says about one.

use std::path::Path;

use tandem_models::{ModelError, Policy};
use tandem_proto::v1::ModelInfo;
use tandem_registry::{Loaded, SlotError};
use tandem_wire::grid_to_wire;

/// A loaded policy version.
pub type LoadedModel = Loaded<Policy>;

/// The current policy and the versions trials pinned.
pub type ModelSlot = tandem_registry::ModelSlot<Policy>;

/// Why the agent cannot answer.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// No model is loaded, or the requested version is not prepared.
    #[error(transparent)]
    Slot(#[from] SlotError),
    /// The model could not be loaded.
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// Loads a checkpoint directory as `version`.
///
/// # Errors
/// [`AgentError::Model`] if it is not a loadable policy.
pub fn load(dir: &Path, version: String) -> Result<LoadedModel, AgentError> {
    Ok(Loaded {
        version,
        model: Policy::load(dir)?,
    })
}

/// The model's description for `Info`.
pub fn info(model: &LoadedModel) -> ModelInfo {
    ModelInfo {
        version: model.version.clone(),
        kind: "policy".to_owned(),
        input_len: model.model.input_len() as u32,
        grid: Some(grid_to_wire(&model.model.manifest().features.grid)),
        history_len: 0,
    }
}
