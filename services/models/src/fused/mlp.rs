//! Multi-layer perceptrons over slices of a shared parameter buffer.

use serde::{Deserialize, Serialize};

/// A layer's non-linearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// `tanh`, the hidden activation of the paper's networks.
    Tanh,
    /// No activation (output layers).
    Identity,
}

/// One linear layer and where its parameters live.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LayerSpec {
    /// Parameter name prefix, e.g. `actor.0` (tensors `actor.0.weight`, `actor.0.bias`).
    pub name: String,
    /// Input width.
    pub inputs: usize,
    /// Output width.
    pub outputs: usize,
    /// Applied after the affine map.
    pub activation: Activation,
    /// Offset of `W` in the parameter buffer; `b` follows it.
    pub offset: usize,
}

impl LayerSpec {
    /// Offset of the bias.
    pub fn bias_offset(&self) -> usize {
        self.offset + self.inputs * self.outputs
    }

    /// Number of parameters, `W` and `b`.
    pub fn len(&self) -> usize {
        self.outputs * (self.inputs + 1)
    }

    /// Whether the layer has no parameters (never, for a valid layer).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// An MLP: layers in order, all parameters in one caller-owned buffer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Mlp {
    layers: Vec<LayerSpec>,
}

/// Activations of one forward pass, kept for the backward pass. Buffers grow
/// to the largest batch seen and are then reused.
#[derive(Debug, Clone, Default)]
pub struct Tape {
    /// `acts[0]` is the input; `acts[i + 1]` the output of layer `i`.
    acts: Vec<Vec<f32>>,
    /// Scratch gradients with respect to each layer's output.
    grads: Vec<Vec<f32>>,
    batch: usize,
}

impl Mlp {
    /// Lays out an MLP with `sizes[0]` inputs and `sizes[i]` units in layer
    /// `i`, tanh between layers and none after the last, with parameters
    /// starting at `offset`. Layers are named `{prefix}.{i}`.
    pub fn new(prefix: &str, sizes: &[usize], offset: usize) -> Self {
        let mut layers = Vec::with_capacity(sizes.len().saturating_sub(1));
        let mut at = offset;
        for (i, pair) in sizes.windows(2).enumerate() {
            let spec = LayerSpec {
                name: format!("{prefix}.{i}"),
                inputs: pair[0],
                outputs: pair[1],
                activation: if i + 2 == sizes.len() {
                    Activation::Identity
                } else {
                    Activation::Tanh
                },
                offset: at,
            };
            at += spec.len();
            layers.push(spec);
        }
        Self { layers }
    }

    /// The layers.
    pub fn layers(&self) -> &[LayerSpec] {
        &self.layers
    }

    /// Input width.
    pub fn inputs(&self) -> usize {
        self.layers[0].inputs
    }

    /// Output width.
    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1].outputs
    }

    /// One past the last parameter this MLP uses.
    pub fn end(&self) -> usize {
        let last = &self.layers[self.layers.len() - 1];
        last.offset + last.len()
    }

    /// Forward pass of `batch` rows of `x`; returns the output rows, which stay
    /// in `tape` for [`Mlp::backward`].
    pub fn forward<'t>(
        &self,
        params: &[f32],
        x: &[f32],
        batch: usize,
        tape: &'t mut Tape,
    ) -> &'t [f32] {
        debug_assert_eq!(x.len(), batch * self.inputs());
        tape.prepare(self, batch);
        tape.acts[0][..x.len()].copy_from_slice(x);
        for (i, layer) in self.layers.iter().enumerate() {
            let (done, rest) = tape.acts.split_at_mut(i + 1);
            let input = &done[i][..batch * layer.inputs];
            let output = &mut rest[0][..batch * layer.outputs];
            affine(params, layer, input, batch, output);
            if layer.activation == Activation::Tanh {
                output.iter_mut().for_each(|v| *v = tanh(*v));
            }
        }
        &tape.acts[self.layers.len()][..batch * self.outputs()]
    }

    /// Backward pass for the latest forward pass on `tape`: adds the gradient
    /// of the loss with respect to every parameter to `grads`, given
    /// `d_out`, its gradient with respect to the outputs.
    pub fn backward(&self, params: &[f32], grads: &mut [f32], tape: &mut Tape, d_out: &[f32]) {
        let batch = tape.batch;
        let last = self.layers.len() - 1;
        tape.grads[last][..d_out.len()].copy_from_slice(d_out);
        for i in (0..self.layers.len()).rev() {
            let layer = &self.layers[i];
            let n = batch * layer.outputs;
            // Through the activation: d_z = d_h * (1 - h²) for tanh.
            if layer.activation == Activation::Tanh {
                let h = &tape.acts[i + 1][..n];
                for (g, &h) in tape.grads[i][..n].iter_mut().zip(h) {
                    *g *= 1.0 - h * h;
                }
            }
            let input = &tape.acts[i][..batch * layer.inputs];
            let d_z = &tape.grads[i][..n];
            // dW += d_zᵀ · x  ([out × batch] · [batch × in]).
            let (w_grad, rest) = grads[layer.offset..].split_at_mut(layer.inputs * layer.outputs);
            sgemm(
                layer.outputs,
                batch,
                layer.inputs,
                (d_z, 1, layer.outputs),
                (input, layer.inputs, 1),
                1.0,
                w_grad,
            );
            // db += Σ_batch d_z.
            let b_grad = &mut rest[..layer.outputs];
            for row in d_z.chunks_exact(layer.outputs) {
                for (g, &d) in b_grad.iter_mut().zip(row) {
                    *g += d;
                }
            }
            if i > 0 {
                // d_x = d_z · W  ([batch × out] · [out × in]).
                let (before, after) = tape.grads.split_at_mut(i);
                let d_x = &mut before[i - 1][..batch * layer.inputs];
                let w = &params[layer.offset..layer.bias_offset()];
                d_x.fill(0.0);
                sgemm(
                    batch,
                    layer.outputs,
                    layer.inputs,
                    (&after[0][..n], layer.outputs, 1),
                    (w, layer.inputs, 1),
                    0.0,
                    d_x,
                );
            }
        }
    }
}

impl Tape {
    fn prepare(&mut self, mlp: &Mlp, batch: usize) {
        let layers = mlp.layers();
        if self.acts.len() != layers.len() + 1 {
            self.acts = vec![Vec::new(); layers.len() + 1];
            self.grads = vec![Vec::new(); layers.len()];
        }
        let widths = std::iter::once(layers[0].inputs).chain(layers.iter().map(|l| l.outputs));
        for (buf, width) in self.acts.iter_mut().zip(widths) {
            if buf.len() < batch * width {
                buf.resize(batch * width, 0.0);
            }
        }
        for (buf, layer) in self.grads.iter_mut().zip(layers) {
            if buf.len() < batch * layer.outputs {
                buf.resize(batch * layer.outputs, 0.0);
            }
        }
        self.batch = batch;
    }
}

/// `tanh` as a rational function, vectorisable (libm's `tanhf` is a call per
/// element and was two thirds of a PPO update's time). The coefficients are
/// Eigen's `ptanh_float`; the result is within a few ulp of `tanh` (tests
/// check 5e-7 absolute), far inside the 1e-5 the gradient checks demand.
#[inline]
pub fn tanh(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_7e-3;
    const B4: f32 = 1.185_347_1e-4;
    const B6: f32 = 1.198_258_4e-6;
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let p = ((((((A13 * x2 + A11) * x2 + A9) * x2 + A7) * x2 + A5) * x2 + A3) * x2 + A1) * x;
    let q = ((B6 * x2 + B4) * x2 + B2) * x2 + B0;
    p / q
}

/// `out = x · Wᵀ + b` for `batch` rows.
fn affine(params: &[f32], layer: &LayerSpec, x: &[f32], batch: usize, out: &mut [f32]) {
    let w = &params[layer.offset..layer.bias_offset()];
    let b = &params[layer.bias_offset()..layer.bias_offset() + layer.outputs];
    for row in out.chunks_exact_mut(layer.outputs) {
        row.copy_from_slice(b);
    }
    // Wᵀ seen through strides: element (k, j) of Wᵀ is W[j * in + k].
    sgemm(
        batch,
        layer.inputs,
        layer.outputs,
        (x, layer.inputs, 1),
        (w, 1, layer.inputs),
        1.0,
        out,
    );
}

/// `c = a · b + beta · c` with `a` `[m × k]` and `b` `[k × n]` given as
/// `(data, row stride, column stride)`, `c` row-major `[m × n]`.
fn sgemm(
    m: usize,
    k: usize,
    n: usize,
    a: (&[f32], usize, usize),
    b: (&[f32], usize, usize),
    beta: f32,
    c: &mut [f32],
) {
    assert!(a.0.len() > (m - 1) * a.1 + (k - 1) * a.2, "a is too short");
    assert!(b.0.len() > (k - 1) * b.1 + (n - 1) * b.2, "b is too short");
    assert!(c.len() >= m * n, "c is too short");
    // SAFETY: the assertions above bound every index matrixmultiply reads or
    // writes within the slices; the slices do not alias (c is exclusive).
    #[allow(unsafe_code)]
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.0.as_ptr(),
            a.1 as isize,
            a.2 as isize,
            b.0.as_ptr(),
            b.1 as isize,
            b.2 as isize,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::tanh;

    #[test]
    fn fast_tanh_matches_libm() {
        let mut worst = 0.0f32;
        let mut x = -12.0f32;
        while x <= 12.0 {
            worst = worst.max((tanh(x) - x.tanh()).abs());
            x += 1e-3;
        }
        assert!(worst < 5e-7, "max error {worst}");
        assert_eq!(tanh(0.0), 0.0);
        assert!((tanh(20.0) - 1.0).abs() < 1e-6 && (tanh(-20.0) + 1.0).abs() < 1e-6);
    }
}
