//! Training the cVAE on libtorch: its networks as `tch` variables made from
//! the fused buffer and copied back, the split by trial, the training pairs
//! (a window and the window decoded for it), balanced epochs, and the
//! validation loss.

use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tandem_env::GridConfig;
use tandem_models::fused::Mlp;
use tandem_models::{ACTION_CLASSES, Cvae, CvaeSpec, ERROR_CLASSES, STEP_CLASSES};
use tch::nn::{self, OptimizerConfig};
use tch::{Device, Kind, Tensor};

use super::{CvaeConfig, CvaeError, CvaeTrained, Objective, Windows};
use crate::tch_ref::to_vec;

/// The cVAE's networks as libtorch variables initialised from the fused buffer.
struct TchCvae {
    vs: nn::VarStore,
    encoder: Vec<(Tensor, Tensor, bool)>,
    decoder: Vec<(Tensor, Tensor, bool)>,
}

impl TchCvae {
    fn new(cvae: &Cvae, device: Device) -> Self {
        let vs = nn::VarStore::new(device);
        let make = |mlp: &Mlp| {
            let last = mlp.layers().len() - 1;
            mlp.layers()
                .iter()
                .enumerate()
                .map(|(i, l)| {
                    let mut path = vs.root();
                    for part in l.name.split('.') {
                        path = path / part;
                    }
                    let w = Tensor::from_slice(&cvae.params()[l.offset..l.bias_offset()])
                        .reshape([l.outputs as i64, l.inputs as i64]);
                    let b = Tensor::from_slice(
                        &cvae.params()[l.bias_offset()..l.bias_offset() + l.outputs],
                    );
                    (
                        path.var_copy("weight", &w),
                        path.var_copy("bias", &b),
                        i != last,
                    )
                })
                .collect::<Vec<_>>()
        };
        let encoder = make(cvae.encoder());
        let decoder = make(cvae.decoder());
        Self {
            vs,
            encoder,
            decoder,
        }
    }

    fn mlp(layers: &[(Tensor, Tensor, bool)], x: &Tensor) -> Tensor {
        let mut h = x.shallow_clone();
        for (w, b, tanh) in layers {
            h = h.matmul(&w.tr()) + b;
            if *tanh {
                h = h.tanh();
            }
        }
        h
    }

    /// Loss of a batch; `sample` draws z (training), else z = μ.
    fn loss(
        &self,
        spec: &CvaeSpec,
        x: &Tensor,
        s: &Tensor,
        y: &Tensor,
        sample: bool,
        kl_weight: f64,
    ) -> Tensor {
        let z_dim = spec.z_dim as i64;
        let enc = Self::mlp(&self.encoder, x);
        let mu = enc.narrow(1, 0, z_dim);
        let logvar = enc.narrow(1, z_dim, z_dim);
        let z = if sample {
            &mu + (&logvar * 0.5).exp() * mu.randn_like()
        } else {
            mu.shallow_clone()
        };
        let logits = Self::mlp(&self.decoder, &Tensor::cat(&[s, &z], 1));
        let mut recon = Tensor::zeros([], (Kind::Float, x.device()));
        let mut col = 0i64;
        let heads = (0..spec.history).flat_map(|_| [ERROR_CLASSES, ACTION_CLASSES]);
        for (head, classes) in heads.enumerate() {
            let part = logits.narrow(1, col, classes as i64);
            let target = y.narrow(1, head as i64, 1).squeeze_dim(1);
            recon += part.cross_entropy_for_logits(&target);
            col += classes as i64;
        }
        let kl = ((&logvar + 1.0) - mu.pow_tensor_scalar(2) - logvar.exp())
            .sum_dim_intlist(1, false, Kind::Float)
            .mean(Kind::Float)
            * -0.5;
        recon + kl * kl_weight
    }

    /// Copies the trained variables back into the fused buffer.
    fn write_back(&self, cvae: &mut Cvae) {
        let layers: Vec<_> = cvae
            .encoder()
            .layers()
            .iter()
            .chain(cvae.decoder().layers())
            .cloned()
            .collect();
        for (l, (w, b, _)) in layers.iter().zip(self.encoder.iter().chain(&self.decoder)) {
            cvae.params_mut()[l.offset..l.bias_offset()].copy_from_slice(&to_vec(w));
            cvae.params_mut()[l.bias_offset()..l.bias_offset() + l.outputs]
                .copy_from_slice(&to_vec(b));
        }
    }
}

/// The windows `idx` grouped by their trial's human label (labels without
/// such a window left out).
fn windows_by_label(windows: &Windows, idx: &[usize]) -> Vec<Vec<usize>> {
    let (classes, of) = windows.classes();
    let mut groups = vec![Vec::new(); classes.len()];
    for &i in idx {
        groups[of[i]].push(i);
    }
    groups.retain(|g| !g.is_empty());
    groups
}

/// `total` windows drawn with replacement, as many from every group.
fn balanced_draw(groups: &[Vec<usize>], total: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let per_group = total.div_ceil(groups.len().max(1));
    let mut out = Vec::with_capacity(per_group * groups.len());
    for g in groups {
        out.extend((0..per_group).map(|_| g[rng.random_range(0..g.len())]));
    }
    out.shuffle(rng);
    out
}

/// Rows `idx` of a row-major `[n × width]` buffer as a tensor on `device`.
fn gather<T: tch::kind::Element + Copy>(
    data: &[T],
    width: usize,
    idx: &[usize],
    device: Device,
) -> Tensor {
    let mut out = Vec::with_capacity(idx.len() * width);
    for &i in idx {
        out.extend_from_slice(&data[i * width..(i + 1) * width]);
    }
    Tensor::from_slice(&out)
        .reshape([idx.len() as i64, width as i64])
        .to_device(device)
}

fn device(name: &str) -> Result<Device, CvaeError> {
    match name {
        "cpu" => Ok(Device::Cpu),
        "cuda" if tch::Cuda::is_available() => Ok(Device::Cuda(0)),
        "auto" => Ok(Device::cuda_if_available()),
        other => Err(CvaeError::Device(other.to_owned())),
    }
}

/// Which of `n_trials` trials train (`true`): a shuffled `fraction` of
/// them, at least one each way.
fn split_trials(n_trials: usize, fraction: f64, rng: &mut ChaCha8Rng) -> Vec<bool> {
    let mut order: Vec<usize> = (0..n_trials).collect();
    order.shuffle(rng);
    let n_train = ((n_trials as f64 * fraction).round() as usize).clamp(1, n_trials - 1);
    let mut train = vec![false; n_trials];
    for &t in &order[..n_train] {
        train[t] = true;
    }
    train
}

/// The training pairs of a set of windows: the window z1 is encoded from,
/// and the window whose states and classes the decoder is given and asked
/// for (the same one, or the trial's next under [`Objective::Predict`]).
struct Pairs<'a> {
    windows: &'a Windows,
    objective: Objective,
    device: Device,
    /// Encoder inputs, decoder states and targets per window.
    widths: (usize, usize, usize),
}

impl Pairs<'_> {
    /// The window decoded for window `i`, if it has one.
    fn target(&self, i: usize) -> Option<usize> {
        match self.objective {
            Objective::Reconstruct => Some(i),
            Objective::Predict => self.windows.next[i],
        }
    }

    /// Windows `idx` as tensors: the encoder's inputs, and their decoded
    /// windows' states and classes.
    fn tensors(&self, idx: &[usize]) -> (Tensor, Tensor, Tensor) {
        let decoded: Vec<usize> = idx.iter().filter_map(|&i| self.target(i)).collect();
        let (xw, sw, yw) = self.widths;
        (
            gather(&self.windows.inputs, xw, idx, self.device),
            gather(&self.windows.states, sw, &decoded, self.device),
            gather(&self.windows.targets, yw, &decoded, self.device),
        )
    }
}

/// The standard deviation of the training noise on each column of the
/// encoder's input, `[1 × encoder_inputs]`: each step's one-hot classes get
/// `noise_std`, its grid features `state_noise_std`.
fn encoder_noise(spec: &CvaeSpec, config: &CvaeConfig, device: Device) -> Tensor {
    let step: Vec<f32> = (0..spec.step_len())
        .map(|c| {
            let std = if c < STEP_CLASSES {
                config.noise_std
            } else {
                config.state_noise_std
            };
            std as f32
        })
        .collect();
    Tensor::from_slice(&step)
        .repeat([spec.history as i64])
        .unsqueeze(0)
        .to_device(device)
}

/// One epoch over the windows `order`, in minibatches, inputs noised; the
/// mean training loss.
fn train_epoch(
    net: &TchCvae,
    opt: &mut nn::Optimizer,
    spec: &CvaeSpec,
    pairs: &Pairs<'_>,
    order: &[usize],
    config: &CvaeConfig,
) -> f64 {
    let mut total = 0.0;
    let mut batches = 0usize;
    let x_noise = encoder_noise(spec, config, pairs.device);
    for batch in order.chunks(config.batch_size) {
        let (x, s, y) = pairs.tensors(batch);
        let x = &x + x.randn_like() * &x_noise;
        let s = &s + s.randn_like() * config.state_noise_std;
        let loss = net.loss(spec, &x, &s, &y, true, config.kl_weight);
        opt.backward_step(&loss);
        total += loss.double_value(&[]);
        batches += 1;
    }
    total / batches.max(1) as f64
}

/// Trains the cVAE, splitting by trial (70/30 by default). `on_epoch` gets
/// `(epoch, train loss, validation loss)`.
///
/// # Errors
/// [`CvaeError::TooFewTrials`] with fewer than two trials.
pub fn train_cvae(
    grid: &GridConfig,
    windows: &Windows,
    config: &CvaeConfig,
    mut on_epoch: impl FnMut(usize, f64, f64),
) -> Result<CvaeTrained, CvaeError> {
    let n_trials = windows.trials.len();
    if n_trials < 2 {
        return Err(CvaeError::TooFewTrials(n_trials));
    }
    if config.history != windows.history {
        return Err(CvaeError::HistoryMismatch {
            config: config.history,
            windows: windows.history,
        });
    }
    let device = device(&config.device)?;
    tch::manual_seed(config.seed as i64);
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let train_trials = split_trials(n_trials, config.train_fraction, &mut rng);
    let spec = CvaeSpec::with_history(grid, windows.history);
    let pairs = Pairs {
        windows,
        objective: config.objective,
        device,
        widths: (
            spec.encoder_inputs(),
            spec.history * spec.grid_features,
            2 * spec.history,
        ),
    };
    let (train_idx, val_idx): (Vec<usize>, Vec<usize>) = (0..windows.len())
        .filter(|&i| pairs.target(i).is_some())
        .partition(|&i| train_trials[windows.trial[i]]);
    if train_idx.is_empty() || val_idx.is_empty() {
        return Err(CvaeError::NoPairs);
    }

    let mut cvae = Cvae::new(spec.clone(), &mut rng);
    let net = TchCvae::new(&cvae, device);
    let mut opt = nn::Adam::default().build(&net.vs, config.learning_rate)?;
    let val = pairs.tensors(&val_idx);
    let val_loss = |net: &TchCvae| -> f64 {
        tch::no_grad(|| {
            net.loss(&spec, &val.0, &val.1, &val.2, false, config.kl_weight)
                .double_value(&[])
        })
    };
    let initial_val_loss = val_loss(&net);
    let mut train_curve = Vec::with_capacity(config.epochs);
    let mut val_curve = Vec::with_capacity(config.epochs);
    let by_label = windows_by_label(windows, &train_idx);
    let mut shuffled = train_idx.clone();
    for epoch in 0..config.epochs {
        if config.balance {
            shuffled = balanced_draw(&by_label, train_idx.len(), &mut rng);
        } else {
            shuffled.shuffle(&mut rng);
        }
        let train = train_epoch(&net, &mut opt, &spec, &pairs, &shuffled, config);
        let val = val_loss(&net);
        train_curve.push(train);
        val_curve.push(val);
        on_epoch(epoch, train, val);
    }
    net.write_back(&mut cvae);
    Ok(CvaeTrained {
        cvae,
        initial_val_loss,
        train_loss: train_curve,
        val_loss: val_curve,
        train_trials,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_features_get_their_own_noise_and_the_classes_theirs() {
        let spec = CvaeSpec::with_history(&GridConfig::default(), 3);
        let config = CvaeConfig {
            noise_std: 0.05,
            state_noise_std: 2.0,
            ..CvaeConfig::default()
        };
        let noise = to_vec(&encoder_noise(&spec, &config, Device::Cpu));
        assert_eq!(noise.len(), spec.encoder_inputs());
        for (c, &std) in noise.iter().enumerate() {
            let expected = if c % spec.step_len() < STEP_CLASSES {
                0.05
            } else {
                2.0
            };
            assert_eq!(std, expected, "column {c}");
        }
    }
}
