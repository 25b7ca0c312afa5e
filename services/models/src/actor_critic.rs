//! The actor-critic of Stage I and III: separate 2×64 tanh MLPs for the policy
//! (logits over the four actions) and the value, as Stable-Baselines3's
//! `MlpPolicy`, with its orthogonal initialisation (gain √2 for hidden layers,
//! 0.01 for the action layer, 1 for the value layer; biases zero).

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::checkpoint::Slot;
use crate::fused::{LayerSpec, Mlp, Tape};
use crate::init::orthogonal;

/// The shape of an actor-critic.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActorCriticSpec {
    /// Input features.
    pub inputs: usize,
    /// Hidden layer widths (the paper: `[64, 64]`).
    pub hidden: Vec<usize>,
    /// Number of discrete actions.
    pub actions: usize,
}

impl ActorCriticSpec {
    /// The paper's network for `inputs` features and 4 actions.
    pub fn paper(inputs: usize) -> Self {
        Self {
            inputs,
            hidden: vec![64, 64],
            actions: 4,
        }
    }
}

/// Actor and critic MLPs over one parameter buffer (actor first).
#[derive(Debug, Clone)]
pub struct ActorCritic {
    spec: ActorCriticSpec,
    actor: Mlp,
    critic: Mlp,
    params: Vec<f32>,
}

impl ActorCritic {
    /// A network with every parameter zero.
    pub fn zeros(spec: ActorCriticSpec) -> Self {
        let sizes = |out: usize| {
            let mut s = vec![spec.inputs];
            s.extend(&spec.hidden);
            s.push(out);
            s
        };
        let actor = Mlp::new("actor", &sizes(spec.actions), 0);
        let critic = Mlp::new("critic", &sizes(1), actor.end());
        let params = vec![0.0; critic.end()];
        Self {
            spec,
            actor,
            critic,
            params,
        }
    }

    /// A freshly initialised network.
    pub fn new<R: Rng + ?Sized>(spec: ActorCriticSpec, rng: &mut R) -> Self {
        let mut net = Self::zeros(spec);
        let last_actor = net.actor.layers().len() - 1;
        let last_critic = net.critic.layers().len() - 1;
        let layers: Vec<_> =
            net.actor
                .layers()
                .iter()
                .enumerate()
                .map(|(i, l)| (l.clone(), if i == last_actor { 0.01 } else { 2f32.sqrt() }))
                .chain(
                    net.critic.layers().iter().enumerate().map(|(i, l)| {
                        (l.clone(), if i == last_critic { 1.0 } else { 2f32.sqrt() })
                    }),
                )
                .collect();
        for (layer, gain) in layers {
            let w = &mut net.params[layer.offset..layer.bias_offset()];
            orthogonal(w, layer.outputs, layer.inputs, gain, rng);
        }
        net
    }

    /// The shape.
    pub fn spec(&self) -> &ActorCriticSpec {
        &self.spec
    }

    /// The policy MLP (its output: action logits).
    pub fn actor(&self) -> &Mlp {
        &self.actor
    }

    /// The value MLP (its output: one value).
    pub fn critic(&self) -> &Mlp {
        &self.critic
    }

    /// All parameters, actor then critic.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// All parameters, mutably (for the optimiser).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// Every tensor's name, place in the buffer and shape: `{layer}.weight`
    /// `[out, in]` and `{layer}.bias` `[out]`, the names PyTorch's `nn.Linear`
    /// would use.
    pub fn slots(&self) -> Vec<Slot> {
        layer_slots(self.actor.layers().iter().chain(self.critic.layers()))
    }

    /// Every tensor as `(name, shape, data)`.
    pub fn tensors(&self) -> Vec<(String, Vec<usize>, &[f32])> {
        self.slots()
            .into_iter()
            .map(|(name, range, shape)| (name, shape, &self.params[range]))
            .collect()
    }

    /// The greedy action (arg-max logit, lowest index on ties) for one feature row.
    pub fn greedy(&self, features: &[f32], tape: &mut Tape) -> usize {
        let logits = self.actor.forward(&self.params, features, 1, tape);
        argmax(logits)
    }
}

/// Index of the largest value; the first on ties.
pub fn argmax(values: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = i;
        }
    }
    best
}

/// The weight and bias slots of a sequence of layers.
pub(crate) fn layer_slots<'a>(layers: impl Iterator<Item = &'a LayerSpec>) -> Vec<Slot> {
    layers
        .flat_map(|l| {
            let b = l.bias_offset();
            [
                (
                    format!("{}.weight", l.name),
                    l.offset..b,
                    vec![l.outputs, l.inputs],
                ),
                (
                    format!("{}.bias", l.name),
                    b..b + l.outputs,
                    vec![l.outputs],
                ),
            ]
        })
        .collect()
}
