//! Saved models for Python: a checkpoint's manifest and tensors as NumPy
//! arrays (`tandem.load_policy` builds NumPy and PyTorch networks from
//! them), the models shipped with Tandem, and the fused engine's own
//! forward pass as the reference a Python network is checked against.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use tandem_models::fused::Tape;
use tandem_models::{Checkpoint, Policy};

use crate::error::{model_error, value_error};

/// The models `tandem up` ships (DESIGN §5's three stages), built in.
const SHIPPED: [(&str, &str, &[u8]); 3] = [
    (
        "pretrain",
        include_str!("../../services/models/assets/pretrain/manifest.json"),
        include_bytes!("../../services/models/assets/pretrain/model.safetensors"),
    ),
    (
        "cvae",
        include_str!("../../services/models/assets/cvae/manifest.json"),
        include_bytes!("../../services/models/assets/cvae/model.safetensors"),
    ),
    (
        "shared",
        include_str!("../../services/models/assets/shared/manifest.json"),
        include_bytes!("../../services/models/assets/shared/model.safetensors"),
    ),
];

/// A checkpoint by directory, or by a shipped model's name (`pretrain`,
/// `cvae`, `shared`) when no such directory exists.
pub fn checkpoint(source: &str) -> PyResult<Checkpoint<'static>> {
    let dir = Path::new(source);
    if dir.is_dir() {
        return Checkpoint::read(dir).map_err(model_error);
    }
    SHIPPED
        .iter()
        .find(|(name, _, _)| *name == source)
        .map(|&(name, manifest, weights)| Checkpoint {
            origin: PathBuf::from(format!("<shipped {name}>")),
            manifest: Cow::Borrowed(manifest),
            weights: Cow::Borrowed(weights),
        })
        .ok_or_else(|| {
            value_error(format!(
                "{source:?} is neither a model directory nor a shipped model \
                 (pretrain, cvae, shared)"
            ))
        })
}

/// A checkpoint's manifest (JSON text, checked) and its tensors by name as
/// float32 arrays of their shapes.
#[pyfunction]
pub fn read_checkpoint<'py>(
    py: Python<'py>,
    source: &str,
) -> PyResult<(String, Bound<'py, PyDict>)> {
    let checkpoint = checkpoint(source)?;
    checkpoint.parse_manifest().map_err(model_error)?;
    let tensors = PyDict::new(py);
    for (name, (shape, data)) in checkpoint.tensors().map_err(model_error)? {
        let array = PyArray1::from_vec(py, data).reshape(shape)?;
        tensors.set_item(name, array)?;
    }
    Ok((checkpoint.manifest.into_owned(), tensors))
}

/// A policy on the fused engine, as the agent service runs it.
#[pyclass(module = "tandem._native")]
pub struct NativePolicy {
    policy: Policy,
    tape: Tape,
}

#[pymethods]
impl NativePolicy {
    /// Loads a policy directory or a shipped policy (`pretrain`, `shared`).
    #[new]
    fn new(source: &str) -> PyResult<Self> {
        Ok(Self {
            policy: Policy::from_checkpoint(&checkpoint(source)?).map_err(model_error)?,
            tape: Tape::default(),
        })
    }

    /// Log-probabilities of the four actions for a batch of inputs
    /// (`batch × input_len`), as a flat list of `batch × 4`.
    fn log_probs(&mut self, features: PyReadonlyArray2<'_, f32>) -> PyResult<Vec<f32>> {
        let inputs = self.policy.input_len();
        let shape = features.shape();
        if shape[1] != inputs {
            return Err(value_error(format!(
                "inputs of {} features, the policy reads {inputs}",
                shape[1]
            )));
        }
        let flat = features.as_slice().map_err(value_error)?;
        Ok(self
            .policy
            .decide(flat, shape[0], &mut self.tape)
            .into_iter()
            .flat_map(|(_, lp)| lp)
            .collect())
    }
}
