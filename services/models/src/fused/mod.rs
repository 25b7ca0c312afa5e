//! A fused engine for the small MLPs of PPO: forward, backward and Adam over
//! one contiguous parameter buffer, with `matrixmultiply`'s SGEMM.
//!
//! Why: libtorch dispatches every small op separately; a PPO minibatch of 32
//! samples through two 2×64 MLPs costs about 570 µs op by op in `tch`, which
//! caps training near 5,600 samples/s. The arithmetic is about 2.7 MFLOP, so a
//! hand-written pass over preallocated buffers is an order of magnitude faster.
//! `tch` stays the reference: tests check these gradients against its autograd.
//!
//! Layout: each linear layer stores `W` as `[out × in]` row-major (PyTorch's
//! layout) followed by `b` `[out]`; activations are row-major `[batch × width]`.

mod adam;
mod mlp;

pub use adam::{Adam, AdamConfig};
pub use mlp::{Activation, LayerSpec, Mlp, Tape, tanh};
