//! A checkpoint directory: `model.safetensors` (f32 tensors) next to
//! `manifest.json`.

use std::collections::BTreeMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::ModelError;

/// The weights file of a checkpoint directory.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// The manifest file of a checkpoint directory.
pub const MANIFEST_FILE: &str = "manifest.json";

/// A tensor read from disk: its shape and values.
pub type LoadedTensor = (Vec<usize>, Vec<f32>);

/// Writes f32 tensors `(name, shape, data)` as safetensors.
///
/// # Errors
/// [`ModelError::Io`] if the file cannot be written.
pub fn write_tensors(
    path: &Path,
    tensors: &[(String, Vec<usize>, &[f32])],
) -> Result<(), ModelError> {
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|(name, shape, data)| {
            let raw = data.iter().flat_map(|v| v.to_le_bytes()).collect();
            (name.clone(), shape.clone(), raw)
        })
        .collect();
    let views = bytes.iter().map(|(name, shape, raw)| {
        let view = TensorView::new(Dtype::F32, shape.clone(), raw)
            .unwrap_or_else(|e| unreachable!("shape and data agree by construction: {e}"));
        (name.as_str(), view)
    });
    let encoded = safetensors::serialize(views, None).map_err(|e| ModelError::Weights {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    std::fs::write(path, encoded).map_err(|source| ModelError::Io {
        path: path.to_owned(),
        source,
    })
}

/// Reads every f32 tensor of a safetensors file.
///
/// # Errors
/// [`ModelError::Io`], or [`ModelError::Weights`] for a malformed file or a
/// tensor that is not f32.
pub fn read_tensors(path: &Path) -> Result<BTreeMap<String, LoadedTensor>, ModelError> {
    let bytes = std::fs::read(path).map_err(|source| ModelError::Io {
        path: path.to_owned(),
        source,
    })?;
    let weights = |message: String| ModelError::Weights {
        path: path.to_owned(),
        message,
    };
    let file = SafeTensors::deserialize(&bytes).map_err(|e| weights(e.to_string()))?;
    let mut out = BTreeMap::new();
    for (name, view) in file.tensors() {
        if view.dtype() != Dtype::F32 {
            return Err(weights(format!(
                "tensor {name} is {:?}, expected F32",
                view.dtype()
            )));
        }
        let data = view
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        out.insert(name, (view.shape().to_vec(), data));
    }
    Ok(out)
}
