//! The encoder service: `z1` of the cVAE encoder for a window of a trial's
//! history, for the orchestrator (one call, or a long-lived stream answered
//! in ready batches), hot-swapping to versions the model registry publishes.

mod service;

pub use service::{EncoderModel, EncoderService, EncoderSlot, LoadedEncoder, serve};
