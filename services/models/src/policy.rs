//! Saved policies: writing a trained actor-critic with its manifest, loading
//! and checking one, and greedy inference.

use std::collections::BTreeMap;
use std::path::Path;

use tandem_env::Action;
use tandem_env::human::GreedyPolicy;

use crate::actor_critic::{ActorCritic, ActorCriticSpec, argmax};
use crate::checkpoint::{Checkpoint, save_checkpoint};
use crate::error::ModelError;
use crate::fused::Tape;
use crate::manifest::{FORMAT, Features, LayerEntry, Manifest, ModelKind};

/// A loaded policy, ready for greedy inference.
#[derive(Debug, Clone)]
pub struct Policy {
    manifest: Manifest,
    net: ActorCritic,
    tape: Tape,
}

/// The manifest's layer list for a network.
pub fn architecture(net: &ActorCritic) -> Vec<LayerEntry> {
    net.actor()
        .layers()
        .iter()
        .chain(net.critic().layers())
        .map(LayerEntry::from)
        .collect()
}

/// Saves a policy to `dir` (created if missing).
///
/// # Errors
/// [`ModelError::Io`] if the directory or files cannot be written.
pub fn save_policy(
    dir: &Path,
    net: &ActorCritic,
    features: Features,
    training: serde_json::Value,
    metrics: BTreeMap<String, f64>,
) -> Result<Manifest, ModelError> {
    let manifest = Manifest {
        format: FORMAT.to_owned(),
        kind: ModelKind::Policy,
        architecture: architecture(net),
        features,
        training,
        metrics,
    };
    save_checkpoint(dir, &manifest, &net.tensors())?;
    Ok(manifest)
}

impl Policy {
    /// Loads a policy directory, checking the weights against the manifest's
    /// architecture.
    ///
    /// # Errors
    /// [`ModelError`] for missing or malformed files, a manifest that is not a
    /// policy, or weights whose names or shapes disagree with it.
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        Self::from_checkpoint(&Checkpoint::read(dir)?)
    }

    /// [`Policy::load`] from a checkpoint's files in memory.
    ///
    /// # Errors
    /// As [`Policy::load`].
    pub fn from_checkpoint(checkpoint: &Checkpoint<'_>) -> Result<Self, ModelError> {
        let manifest_path = checkpoint.manifest_path();
        let manifest = checkpoint.parse_manifest()?;
        let bad = |message: String| ModelError::Manifest {
            path: manifest_path.clone(),
            message,
        };
        if manifest.kind != ModelKind::Policy {
            return Err(bad(format!("a {:?} model is not a policy", manifest.kind)));
        }
        let actor: Vec<&LayerEntry> = manifest
            .architecture
            .iter()
            .filter(|l| l.name.starts_with("actor."))
            .collect();
        let (Some(first), Some(last)) = (actor.first(), actor.last()) else {
            return Err(bad("no actor layers".to_owned()));
        };
        let spec = ActorCriticSpec {
            inputs: first.inputs,
            hidden: actor[..actor.len() - 1].iter().map(|l| l.outputs).collect(),
            actions: last.outputs,
        };
        let mut net = ActorCritic::zeros(spec);
        if architecture(&net) != manifest.architecture {
            return Err(bad(
                "the architecture is not an actor-critic of tanh MLPs".to_owned()
            ));
        }
        if manifest.features.len != net.spec().inputs {
            return Err(bad(format!(
                "features have length {}, the network reads {}",
                manifest.features.len,
                net.spec().inputs
            )));
        }
        let slots = net.slots();
        checkpoint.fill(&slots, net.params_mut())?;
        Ok(Self {
            manifest,
            net,
            tape: Tape::default(),
        })
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The network.
    pub fn net(&self) -> &ActorCritic {
        &self.net
    }

    /// Input length the policy reads.
    pub fn input_len(&self) -> usize {
        self.net.spec().inputs
    }

    /// Greedy actions and their log-probabilities for `batch` feature rows,
    /// on the caller's tape (a served policy answers many tasks at once).
    pub fn decide(
        &self,
        features: &[f32],
        batch: usize,
        tape: &mut Tape,
    ) -> Vec<(usize, [f32; 4])> {
        let logits = self
            .net
            .actor()
            .forward(self.net.params(), features, batch, tape);
        logits
            .chunks_exact(4)
            .map(|row| {
                let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let log_sum = row.iter().map(|&z| (z - max).exp()).sum::<f32>().ln() + max;
                (argmax(row), std::array::from_fn(|i| row[i] - log_sum))
            })
            .collect()
    }

    /// Action logits for one feature row.
    pub fn logits(&mut self, features: &[f32]) -> &[f32] {
        self.net
            .actor()
            .forward(self.net.params(), features, 1, &mut self.tape)
    }

    /// The greedy action for one feature row.
    pub fn act(&mut self, features: &[f32]) -> Action {
        let i = argmax(self.logits(features));
        Action::ALL[i]
    }
}

impl GreedyPolicy for Policy {
    fn greedy(&mut self, features: &[f32]) -> Action {
        self.act(features)
    }

    fn preference(&mut self, features: &[f32]) -> [f32; 4] {
        let logits = self.logits(features);
        std::array::from_fn(|i| logits[i])
    }
}
