//! `manifest.json`: what a saved model is, so that loading can refuse a model
//! trained for another grid or input layout instead of acting on garbage.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use tandem_env::GridConfig;

use crate::error::ModelError;
use crate::fused::{Activation, LayerSpec};

/// The manifest format written by this version.
pub const FORMAT: &str = "tandem.model/v1";

/// What kind of model a checkpoint holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// An actor-critic policy (Stage I `π_RP` or Stage III `π_sh`).
    Policy,
    /// The cVAE of Stage II (encoder and decoder).
    Cvae,
}

/// Which feature vector a network reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputLayout {
    /// The grid features of DESIGN §2.
    Grid,
    /// Grid features ++ z1 ++ onehot(a_H + 1) of DESIGN §3.
    Assist,
    /// The cVAE's one-hot history windows (DESIGN §5).
    CvaeWindow,
}

/// One layer, in order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LayerEntry {
    /// Tensor name prefix (`{name}.weight`, `{name}.bias`).
    pub name: String,
    /// Input width.
    pub inputs: usize,
    /// Output width.
    pub outputs: usize,
    /// Activation after the layer.
    pub activation: Activation,
}

impl From<&LayerSpec> for LayerEntry {
    fn from(l: &LayerSpec) -> Self {
        Self {
            name: l.name.clone(),
            inputs: l.inputs,
            outputs: l.outputs,
            activation: l.activation,
        }
    }
}

/// The feature layout a model was trained on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Features {
    /// Which vector.
    pub layout: InputLayout,
    /// Its length.
    pub len: usize,
    /// The grid configuration it was computed on.
    pub grid: GridConfig,
}

impl Features {
    /// A Stage I policy's input: the grid features of DESIGN §2.
    pub fn grid(grid: GridConfig) -> Self {
        Self {
            layout: InputLayout::Grid,
            len: grid.feature_len(),
            grid,
        }
    }

    /// `π_sh`'s input: grid features ++ z1 ++ onehot(a_H + 1) (DESIGN §3).
    pub fn assist(grid: GridConfig) -> Self {
        Self {
            layout: InputLayout::Assist,
            len: grid.feature_len() + tandem_env::Z1_LEN + tandem_env::HUMAN_ONEHOT_LEN,
            grid,
        }
    }
}

/// The contents of `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always [`FORMAT`].
    pub format: String,
    /// Policy or cVAE.
    pub kind: ModelKind,
    /// Every layer of every network, in order.
    pub architecture: Vec<LayerEntry>,
    /// What the model reads.
    pub features: Features,
    /// The training configuration (stage-specific).
    pub training: serde_json::Value,
    /// Evaluation metrics at save time.
    pub metrics: BTreeMap<String, f64>,
}

impl Manifest {
    /// Refuses a model trained on another grid or input layout.
    ///
    /// # Errors
    /// [`ModelError::Mismatch`] naming the difference.
    pub fn check(&self, grid: &GridConfig, layout: InputLayout) -> Result<(), ModelError> {
        if self.features.layout != layout {
            return Err(ModelError::Mismatch(format!(
                "the model reads {:?} features, {:?} were expected",
                self.features.layout, layout
            )));
        }
        let g = &self.features.grid;
        if (g.n_c, g.n_r, g.p_max) != (grid.n_c, grid.n_r, grid.p_max) {
            return Err(ModelError::Mismatch(format!(
                "the model was trained on n_c={} n_r={} p_max={}, the environment has n_c={} n_r={} p_max={}",
                g.n_c, g.n_r, g.p_max, grid.n_c, grid.n_r, grid.p_max
            )));
        }
        Ok(())
    }

    /// Reads and parses a manifest.
    ///
    /// # Errors
    /// [`ModelError::Io`] or [`ModelError::Manifest`].
    pub fn read(path: &Path) -> Result<Self, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses a manifest's text; `path` names where it came from in errors.
    ///
    /// # Errors
    /// [`ModelError::Manifest`].
    pub fn parse(text: &str, path: &Path) -> Result<Self, ModelError> {
        let manifest: Self = serde_json::from_str(text).map_err(|e| ModelError::Manifest {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        if manifest.format != FORMAT {
            return Err(ModelError::Manifest {
                path: path.to_owned(),
                message: format!("format {:?}, expected {FORMAT:?}", manifest.format),
            });
        }
        Ok(manifest)
    }

    /// Writes the manifest, pretty-printed.
    ///
    /// # Errors
    /// [`ModelError::Io`].
    pub fn write(&self, path: &Path) -> Result<(), ModelError> {
        let text = serde_json::to_string_pretty(self).unwrap_or_else(|_| unreachable!());
        std::fs::write(path, text + "\n").map_err(|source| ModelError::Io {
            path: path.to_owned(),
            source,
        })
    }
}
