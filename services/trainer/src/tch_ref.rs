//! The actor-critic in `tch`: the reference for `tandem-models`' fused engine (tests
//! compare forward passes and gradients with libtorch autograd) and the path
//! to a GPU when one is present.

use tch::{Device, Kind, Tensor};

use tandem_models::ActorCritic;
use tandem_models::fused::{Activation, Mlp};

/// One linear layer as libtorch tensors (leaf tensors that track gradients).
#[derive(Debug)]
pub struct TchLinear {
    /// `[out, in]`.
    pub weight: Tensor,
    /// `[out]`.
    pub bias: Tensor,
    /// Applied after the layer.
    pub activation: Activation,
}

/// An MLP in libtorch.
#[derive(Debug)]
pub struct TchMlp {
    /// Layers in order.
    pub layers: Vec<TchLinear>,
}

impl TchMlp {
    /// Copies a fused MLP's parameters to `device`, tracking gradients.
    pub fn from_fused(mlp: &Mlp, params: &[f32], device: Device) -> Self {
        let layers = mlp
            .layers()
            .iter()
            .map(|l| {
                let w = Tensor::from_slice(&params[l.offset..l.bias_offset()])
                    .reshape([l.outputs as i64, l.inputs as i64]);
                let b = Tensor::from_slice(&params[l.bias_offset()..l.bias_offset() + l.outputs]);
                TchLinear {
                    weight: w.to_device(device).set_requires_grad(true),
                    bias: b.to_device(device).set_requires_grad(true),
                    activation: l.activation,
                }
            })
            .collect();
        Self { layers }
    }

    /// `x` `[batch, in]` through every layer.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let mut h = x.shallow_clone();
        for l in &self.layers {
            h = h.matmul(&l.weight.tr()) + &l.bias;
            if l.activation == Activation::Tanh {
                h = h.tanh();
            }
        }
        h
    }

    /// Gradients in the fused layout (`W` then `b` per layer), zeros where
    /// autograd produced none.
    pub fn grads(&self) -> Vec<f32> {
        let mut out = Vec::new();
        for l in &self.layers {
            for t in [&l.weight, &l.bias] {
                let g = t.grad();
                let g = if g.defined() { g } else { t.zeros_like() };
                out.extend(to_vec(&g));
            }
        }
        out
    }
}

/// Actor and critic in libtorch.
#[derive(Debug)]
pub struct TchActorCritic {
    /// Logits network.
    pub actor: TchMlp,
    /// Value network.
    pub critic: TchMlp,
}

impl TchActorCritic {
    /// Copies a fused network to `device`.
    pub fn from_fused(net: &ActorCritic, device: Device) -> Self {
        Self {
            actor: TchMlp::from_fused(net.actor(), net.params(), device),
            critic: TchMlp::from_fused(net.critic(), net.params(), device),
        }
    }

    /// Gradients of actor then critic, in the fused buffer's order.
    pub fn grads(&self) -> Vec<f32> {
        let mut g = self.actor.grads();
        g.extend(self.critic.grads());
        g
    }
}

/// A float tensor's values, flattened.
pub fn to_vec(t: &Tensor) -> Vec<f32> {
    let t = t
        .to_device(Device::Cpu)
        .to_kind(Kind::Float)
        .contiguous()
        .view(-1);
    Vec::<f32>::try_from(&t).unwrap_or_else(|e| unreachable!("a float tensor converts: {e}"))
}
