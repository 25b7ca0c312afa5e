//! Errors of loading, saving and checking models.

use std::path::PathBuf;

use thiserror::Error;

/// Why a model could not be saved, loaded or used.
#[derive(Debug, Error)]
pub enum ModelError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The manifest is not valid JSON of the expected shape.
    #[error("{path}: invalid manifest: {message}")]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The weights file is not valid safetensors, or lacks a tensor.
    #[error("{path}: invalid weights: {message}")]
    Weights {
        /// The weights file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The model was trained for another environment or input layout.
    #[error("model does not fit: {0}")]
    Mismatch(String),
}
