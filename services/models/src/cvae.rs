//! The cVAE of Stage II (DESIGN §5): encoder `q(z1 | ē, ā, s̄)` and decoder
//! `p(ē, ā | s̄, z1)` over windows of `n_h` steps (the paper's 2, or any
//! history length up to [`MAX_HISTORY`]; the window rule is in
//! [`crate::window`]).
//!
//! Both are tanh MLPs in the fused layout, so the trained encoder runs on the
//! fused engine at inference (the encoder service needs no libtorch); training
//! runs on `tch` (see the trainer crate). The encoder outputs `[μ | log σ²]`;
//! inference uses `z1 = μ`.
//!
//! A window step is `onehot(e, 4) ++ onehot(a_H + 1, 5) ++ grid features`,
//! where `e` is the human's angular error against the surrogate optimal action
//! (0°, 90°, 180°, or "none" when the human took no action). The history
//! length is not stored apart: it is the encoder's input width over a step's.

use std::collections::BTreeMap;
use std::path::Path;

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use tandem_env::{GridConfig, Z1_LEN};

use crate::actor_critic::layer_slots;
use crate::checkpoint::{Checkpoint, Slot, save_checkpoint};
use crate::error::ModelError;
use crate::fused::{LayerSpec, Mlp, Tape};
use crate::init::orthogonal;
use crate::manifest::{FORMAT, Features, InputLayout, LayerEntry, Manifest, ModelKind};
use crate::window::{
    ERROR_CLASSES, MAX_HISTORY, PAPER_HISTORY, STEP_CLASSES, WindowStep, action_class,
};

/// The shape of a cVAE.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CvaeSpec {
    /// Grid feature length per step.
    pub grid_features: usize,
    /// Latent size `d_z1`.
    pub z_dim: usize,
    /// Hidden widths of encoder and decoder.
    pub hidden: Vec<usize>,
    /// Steps of history per window (`n_h`).
    pub history: usize,
}

impl CvaeSpec {
    /// The paper's cVAE for a grid: `d_z1 = 5`, 2×64 hidden, `n_h = 2`.
    pub fn paper(grid: &GridConfig) -> Self {
        Self::with_history(grid, PAPER_HISTORY)
    }

    /// The paper's cVAE over `history` steps (clamped to 1..=[`MAX_HISTORY`]).
    pub fn with_history(grid: &GridConfig, history: usize) -> Self {
        Self {
            grid_features: grid.feature_len(),
            z_dim: Z1_LEN,
            hidden: vec![64, 64],
            history: history.clamp(1, MAX_HISTORY),
        }
    }

    /// Per-step width of the encoder input.
    pub fn step_len(&self) -> usize {
        STEP_CLASSES + self.grid_features
    }

    /// Encoder input: the whole window.
    pub fn encoder_inputs(&self) -> usize {
        self.history * self.step_len()
    }

    /// Decoder input: the window's states and `z1`.
    pub fn decoder_inputs(&self) -> usize {
        self.history * self.grid_features + self.z_dim
    }

    /// Decoder output: logits of each step's error and action.
    pub fn decoder_outputs(&self) -> usize {
        self.history * STEP_CLASSES
    }
}

/// Encoder and decoder in one parameter buffer.
#[derive(Debug, Clone)]
pub struct Cvae {
    spec: CvaeSpec,
    encoder: Mlp,
    decoder: Mlp,
    params: Vec<f32>,
    tape: Tape,
}

impl Cvae {
    /// A freshly initialised cVAE (orthogonal weights, gain √2 hidden, 1 out).
    pub fn new<R: Rng + ?Sized>(spec: CvaeSpec, rng: &mut R) -> Self {
        let sizes = |inputs: usize, outputs: usize| {
            let mut s = vec![inputs];
            s.extend(&spec.hidden);
            s.push(outputs);
            s
        };
        let encoder = Mlp::new("encoder", &sizes(spec.encoder_inputs(), 2 * spec.z_dim), 0);
        let decoder = Mlp::new(
            "decoder",
            &sizes(spec.decoder_inputs(), spec.decoder_outputs()),
            encoder.end(),
        );
        let mut params = vec![0.0; decoder.end()];
        for mlp in [&encoder, &decoder] {
            let last = mlp.layers().len() - 1;
            for (i, l) in mlp.layers().iter().enumerate() {
                let gain = if i == last { 1.0 } else { 2f32.sqrt() };
                orthogonal(
                    &mut params[l.offset..l.bias_offset()],
                    l.outputs,
                    l.inputs,
                    gain,
                    rng,
                );
            }
        }
        Self {
            spec,
            encoder,
            decoder,
            params,
            tape: Tape::default(),
        }
    }

    /// The shape.
    pub fn spec(&self) -> &CvaeSpec {
        &self.spec
    }

    /// The encoder MLP (output `[μ | log σ²]`).
    pub fn encoder(&self) -> &Mlp {
        &self.encoder
    }

    /// The decoder MLP (output: logits).
    pub fn decoder(&self) -> &Mlp {
        &self.decoder
    }

    /// All parameters.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// All parameters, mutably (training copies its result back here).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// Writes the encoder input of the window ending with `steps` (the last
    /// 1..=`n_h` steps of a trial, oldest first; fewer are padded at the
    /// front as [`crate::padded`] does, without copying them) into `out`.
    ///
    /// # Panics
    /// If `steps` is empty or longer than `n_h`, or features have the wrong
    /// length.
    pub fn write_window(&self, steps: &[WindowStep], out: &mut [f32]) {
        let n_h = self.spec.history;
        let (Some(first), true) = (steps.first(), steps.len() <= n_h) else {
            panic!("a window holds 1..={n_h} steps, not {}", steps.len());
        };
        let pad = WindowStep::padding(first);
        let rows = std::iter::repeat_n(&pad, n_h - steps.len()).chain(steps);
        let step_len = self.spec.step_len();
        for (step, row) in rows.zip(out.chunks_exact_mut(step_len)) {
            row.fill(0.0);
            row[step.error.index()] = 1.0;
            row[ERROR_CLASSES + action_class(step.human)] = 1.0;
            row[STEP_CLASSES..].copy_from_slice(&step.features);
        }
    }

    /// `z1 = μ` for a batch of encoder inputs (`batch × encoder_inputs`),
    /// written to `out` (`batch × z_dim`).
    pub fn encode_batch(&mut self, windows: &[f32], batch: usize, out: &mut [f32]) {
        let mut tape = std::mem::take(&mut self.tape);
        self.encode_with(windows, batch, out, &mut tape);
        self.tape = tape;
    }

    /// [`Cvae::encode_batch`] with the caller's tape, so one loaded model can
    /// serve many requests at once.
    pub fn encode_with(&self, windows: &[f32], batch: usize, out: &mut [f32], tape: &mut Tape) {
        let z = self.spec.z_dim;
        let enc = self.encoder.forward(&self.params, windows, batch, tape);
        for (row, dst) in enc.chunks_exact(2 * z).zip(out.chunks_exact_mut(z)) {
            dst.copy_from_slice(&row[..z]);
        }
    }

    /// `z1 = μ` for the window ending with `steps` (see [`Cvae::write_window`]).
    pub fn encode(&mut self, steps: &[WindowStep]) -> [f32; Z1_LEN] {
        let mut input = vec![0.0; self.spec.encoder_inputs()];
        self.write_window(steps, &mut input);
        let mut z = [0.0; Z1_LEN];
        self.encode_batch(&input, 1, &mut z);
        z
    }

    fn layers(&self) -> impl Iterator<Item = &LayerSpec> {
        self.encoder.layers().iter().chain(self.decoder.layers())
    }

    /// Every tensor's name, place in the buffer and shape.
    fn slots(&self) -> Vec<Slot> {
        layer_slots(self.layers())
    }

    /// Every tensor as `(name, shape, data)`.
    pub fn tensors(&self) -> Vec<(String, Vec<usize>, &[f32])> {
        self.slots()
            .into_iter()
            .map(|(name, range, shape)| (name, shape, &self.params[range]))
            .collect()
    }

    fn architecture(&self) -> Vec<LayerEntry> {
        self.layers().map(LayerEntry::from).collect()
    }

    /// Saves to `dir` with a manifest.
    ///
    /// # Errors
    /// [`ModelError::Io`] if files cannot be written.
    pub fn save(
        &self,
        dir: &Path,
        grid: &GridConfig,
        training: serde_json::Value,
        metrics: BTreeMap<String, f64>,
    ) -> Result<Manifest, ModelError> {
        let manifest = Manifest {
            format: FORMAT.to_owned(),
            kind: ModelKind::Cvae,
            architecture: self.architecture(),
            features: Features {
                layout: InputLayout::CvaeWindow,
                len: self.spec.encoder_inputs(),
                grid: *grid,
            },
            training,
            metrics,
        };
        save_checkpoint(dir, &manifest, &self.tensors())?;
        Ok(manifest)
    }

    /// Loads a cVAE saved by [`Cvae::save`], checking it against `grid`.
    ///
    /// # Errors
    /// [`ModelError`] for missing or malformed files, another kind of model,
    /// another grid, or weights that disagree with the architecture.
    pub fn load(dir: &Path, grid: &GridConfig) -> Result<(Self, Manifest), ModelError> {
        Self::from_checkpoint(&Checkpoint::read(dir)?, grid)
    }

    /// [`Cvae::load`] from a checkpoint's files in memory.
    ///
    /// # Errors
    /// As [`Cvae::load`].
    pub fn from_checkpoint(
        checkpoint: &Checkpoint<'_>,
        grid: &GridConfig,
    ) -> Result<(Self, Manifest), ModelError> {
        let manifest_path = checkpoint.manifest_path();
        let manifest = checkpoint.parse_manifest()?;
        if manifest.kind != ModelKind::Cvae {
            return Err(ModelError::Mismatch(format!(
                "{} holds a {:?} model, not a cVAE",
                checkpoint.origin.display(),
                manifest.kind
            )));
        }
        manifest.check(grid, InputLayout::CvaeWindow)?;
        let encoder_layers: Vec<_> = manifest
            .architecture
            .iter()
            .filter(|l| l.name.starts_with("encoder."))
            .collect();
        let step_len = STEP_CLASSES + grid.feature_len();
        let inputs = encoder_layers.first().map_or(0, |l| l.inputs);
        let history = inputs / step_len;
        if history == 0 || history > MAX_HISTORY || inputs % step_len != 0 {
            return Err(ModelError::Manifest {
                path: manifest_path,
                message: format!(
                    "the encoder reads {inputs} inputs: not a window of 1..={MAX_HISTORY} steps of {step_len}"
                ),
            });
        }
        let spec = CvaeSpec {
            grid_features: grid.feature_len(),
            z_dim: encoder_layers.last().map_or(0, |l| l.outputs / 2),
            hidden: encoder_layers[..encoder_layers.len().saturating_sub(1)]
                .iter()
                .map(|l| l.outputs)
                .collect(),
            history,
        };
        let mut rng = rand::rngs::SmallRng::seed_from_u64(0);
        let mut cvae = Self::new(spec, &mut rng);
        if cvae.architecture() != manifest.architecture {
            return Err(ModelError::Manifest {
                path: manifest_path,
                message: "the architecture is not a tanh-MLP cVAE for this grid".to_owned(),
            });
        }
        let slots = cvae.slots();
        checkpoint.fill(&slots, &mut cvae.params)?;
        Ok((cvae, manifest))
    }
}
