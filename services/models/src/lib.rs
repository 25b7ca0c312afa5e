//! Tandem's networks: the actor-critic policies of Stages I and III, the cVAE
//! of Stage II, the fused MLP engine that trains the small policies fast, and
//! checkpoints (safetensors + `manifest.json`) with greedy inference.
//!
//! No libtorch here: every service that serves links this crate. The trainer
//! holds the libtorch reference the fused engine is checked against
//! (`tandem_trainer::tch_ref`) and trains the cVAE with it.

mod actor_critic;
mod checkpoint;
mod cvae;
mod error;
pub mod fused;
mod init;
mod manifest;
mod policy;
pub mod seat;
mod window;

pub use actor_critic::{ActorCritic, ActorCriticSpec, argmax};
pub use checkpoint::{
    Checkpoint, LoadedTensor, MANIFEST_FILE, Slot, WEIGHTS_FILE, parse_tensors, read_tensors,
    save_checkpoint, write_tensors,
};
pub use cvae::{Cvae, CvaeSpec};
pub use error::ModelError;
pub use init::orthogonal;
pub use manifest::{FORMAT, Features, InputLayout, LayerEntry, Manifest, ModelKind};
pub use policy::{Policy, architecture, save_policy};
pub use window::{
    ACTION_CLASSES, ERROR_CLASSES, ErrorClass, History, MAX_HISTORY, PAPER_HISTORY, STEP_CLASSES,
    WindowStep, action_class, padded,
};
