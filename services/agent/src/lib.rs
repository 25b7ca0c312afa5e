//! The agent service: greedy decisions of a policy version for the
//! orchestrator (one call, or a long-lived stream whose waiting requests are
//! answered as one batch), hot-swapping to new versions the model registry
//! publishes.

mod model;
mod service;

pub use model::{AgentError, LoadedModel, ModelSlot, info, load};
pub use service::{AgentService, RegistrySource, serve};
