//! A checkpoint directory: `model.safetensors` (f32 tensors) next to
//! `manifest.json`.

use std::collections::BTreeMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::error::ModelError;
use crate::manifest::Manifest;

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

/// A tensor's name, its place in a parameter buffer, and its shape.
pub type Slot = (String, std::ops::Range<usize>, Vec<usize>);

/// Writes a checkpoint directory (created if missing): the tensors and the
/// manifest.
///
/// # Errors
/// [`ModelError::Io`] if the directory or files cannot be written.
pub fn save_checkpoint(
    dir: &Path,
    manifest: &Manifest,
    tensors: &[(String, Vec<usize>, &[f32])],
) -> Result<(), ModelError> {
    std::fs::create_dir_all(dir).map_err(|source| ModelError::Io {
        path: dir.to_owned(),
        source,
    })?;
    write_tensors(&dir.join(WEIGHTS_FILE), tensors)?;
    manifest.write(&dir.join(MANIFEST_FILE))
}

/// Reads a checkpoint's weights into `params`, requiring exactly the tensors
/// of `slots` with their shapes.
///
/// # Errors
/// [`ModelError::Weights`] naming a missing, unexpected or misshapen tensor.
pub fn load_weights(dir: &Path, slots: &[Slot], params: &mut [f32]) -> Result<(), ModelError> {
    let path = dir.join(WEIGHTS_FILE);
    let tensors = read_tensors(&path)?;
    let weights = |message: String| ModelError::Weights {
        path: path.clone(),
        message,
    };
    if tensors.len() != slots.len() {
        return Err(weights(format!(
            "{} tensors, the architecture has {}",
            tensors.len(),
            slots.len()
        )));
    }
    for (name, range, shape) in slots {
        match tensors.get(name) {
            Some((got, data)) if got == shape => params[range.clone()].copy_from_slice(data),
            Some((got, _)) => {
                return Err(weights(format!(
                    "tensor {name} has shape {got:?}, expected {shape:?}"
                )));
            }
            None => return Err(weights(format!("missing tensor {name}"))),
        }
    }
    Ok(())
}
