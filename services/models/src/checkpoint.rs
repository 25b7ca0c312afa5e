//! A checkpoint directory: `model.safetensors` (f32 tensors) next to
//! `manifest.json`.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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
    parse_tensors(&bytes, path)
}

/// Every f32 tensor of safetensors bytes; `path` names where they came from
/// in errors.
///
/// # Errors
/// [`ModelError::Weights`] for malformed bytes or a tensor that is not f32.
pub fn parse_tensors(
    bytes: &[u8],
    path: &Path,
) -> Result<BTreeMap<String, LoadedTensor>, ModelError> {
    let weights = |message: String| ModelError::Weights {
        path: path.to_owned(),
        message,
    };
    let file = SafeTensors::deserialize(bytes).map_err(|e| weights(e.to_string()))?;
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

/// A checkpoint's two files in memory: read from a directory, or built into
/// a binary (the shipped models of `tandem up` and of the Python package).
#[derive(Debug, Clone)]
pub struct Checkpoint<'a> {
    /// Where the files came from, named in errors.
    pub origin: PathBuf,
    /// The manifest's JSON.
    pub manifest: Cow<'a, str>,
    /// The safetensors bytes.
    pub weights: Cow<'a, [u8]>,
}

impl Checkpoint<'static> {
    /// Reads a checkpoint directory's manifest and weights.
    ///
    /// # Errors
    /// [`ModelError::Io`] if either file cannot be read.
    pub fn read(dir: &Path) -> Result<Self, ModelError> {
        let io = |path: PathBuf| {
            move |source| ModelError::Io {
                path: path.clone(),
                source,
            }
        };
        let manifest_path = dir.join(MANIFEST_FILE);
        let weights_path = dir.join(WEIGHTS_FILE);
        Ok(Self {
            origin: dir.to_owned(),
            manifest: std::fs::read_to_string(&manifest_path)
                .map_err(io(manifest_path))?
                .into(),
            weights: std::fs::read(&weights_path)
                .map_err(io(weights_path))?
                .into(),
        })
    }
}

impl Checkpoint<'_> {
    /// Where the manifest came from.
    pub fn manifest_path(&self) -> PathBuf {
        self.origin.join(MANIFEST_FILE)
    }

    /// The parsed manifest.
    ///
    /// # Errors
    /// [`ModelError::Manifest`].
    pub fn parse_manifest(&self) -> Result<Manifest, ModelError> {
        Manifest::parse(&self.manifest, &self.manifest_path())
    }

    /// Every tensor of the weights.
    ///
    /// # Errors
    /// As [`parse_tensors`].
    pub fn tensors(&self) -> Result<BTreeMap<String, LoadedTensor>, ModelError> {
        parse_tensors(&self.weights, &self.origin.join(WEIGHTS_FILE))
    }

    /// Reads the weights into `params`, requiring exactly the tensors of
    /// `slots` with their shapes.
    ///
    /// # Errors
    /// [`ModelError::Weights`] naming a missing, unexpected or misshapen
    /// tensor.
    pub fn fill(&self, slots: &[Slot], params: &mut [f32]) -> Result<(), ModelError> {
        fill_weights(
            &self.tensors()?,
            &self.origin.join(WEIGHTS_FILE),
            slots,
            params,
        )
    }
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

fn fill_weights(
    tensors: &BTreeMap<String, LoadedTensor>,
    path: &Path,
    slots: &[Slot],
    params: &mut [f32],
) -> Result<(), ModelError> {
    let weights = |message: String| ModelError::Weights {
        path: path.to_owned(),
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
