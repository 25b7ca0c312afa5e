//! What the trained encoder knows: linear probes of z1 against the human
//! and the error classes, beside an untrained encoder's (Stage II's report).

use std::collections::{BTreeMap, HashMap};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_models::{Cvae, ERROR_CLASSES, HISTORY};

use super::*;

/// Accuracy of a logistic-regression probe on `z1` telling windows of humans
/// whose label contains `positive` from the others, trained on the training
/// trials' windows and scored on the validation trials'. `None` when either
/// side lacks one of the classes.
pub fn linear_probe(trained: &mut CvaeTrained, windows: &Windows, positive: &str) -> Option<f64> {
    let z = encode_windows(&mut trained.cvae, windows);
    probe(
        &z,
        trained.cvae.spec().z_dim,
        windows,
        &trained.train_trials,
        positive,
    )
}

/// `z1` (the encoder's mean) of every window, row-major `n × z_dim`.
pub fn encode_windows(cvae: &mut Cvae, windows: &Windows) -> Vec<f32> {
    let mut z = vec![0.0f32; windows.len() * cvae.spec().z_dim];
    cvae.encode_batch(&windows.inputs, windows.len(), &mut z);
    z
}

/// What a linear probe reads, beside the trained `z1`: the references that
/// say whether `z1` carries anything about who the human is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeReport {
    /// On the trained encoder's `z1`.
    pub trained: Option<f64>,
    /// On the `z1` of an untrained encoder of the same shape.
    pub untrained: Option<f64>,
    /// On the window's raw error classes (one-hot, both steps).
    pub error_classes: Option<f64>,
    /// On the trained `z1` averaged over the last 5 windows of the trial (a
    /// longer history through the same `n_h = 2` encoder).
    pub mean_z1_5: Option<f64>,
    /// The same over the last 10 windows.
    pub mean_z1_10: Option<f64>,
}

impl ProbeReport {
    /// Probes `positive` against the rest with the trained encoder and the
    /// references.
    pub fn new(trained: &mut CvaeTrained, windows: &Windows, positive: &str) -> Self {
        let z_dim = trained.cvae.spec().z_dim;
        let split = &trained.train_trials;
        let z = encode_windows(&mut trained.cvae, windows);
        let mut fresh = Cvae::new(
            trained.cvae.spec().clone(),
            &mut ChaCha8Rng::seed_from_u64(UNTRAINED_SEED),
        );
        let untrained = encode_windows(&mut fresh, windows);
        let errors = error_onehots(windows);
        Self {
            trained: probe(&z, z_dim, windows, split, positive),
            untrained: probe(&untrained, z_dim, windows, split, positive),
            error_classes: probe(&errors, 2 * ERROR_CLASSES, windows, split, positive),
            mean_z1_5: probe(
                &running_mean(&z, z_dim, windows, 5),
                z_dim,
                windows,
                split,
                positive,
            ),
            mean_z1_10: probe(
                &running_mean(&z, z_dim, windows, 10),
                z_dim,
                windows,
                split,
                positive,
            ),
        }
    }

    /// The manifest's metric names and values (absent probes left out).
    pub fn metrics(&self) -> Vec<(&'static str, f64)> {
        [
            ("probe_accuracy_expert_vs_random", self.trained),
            ("probe_untrained_expert_vs_random", self.untrained),
            ("probe_error_classes_expert_vs_random", self.error_classes),
            ("probe_mean_z1_5_expert_vs_random", self.mean_z1_5),
            ("probe_mean_z1_10_expert_vs_random", self.mean_z1_10),
        ]
        .into_iter()
        .filter_map(|(k, v)| v.map(|v| (k, v)))
        .collect()
    }
}

/// Seed of the untrained reference encoder.
pub(super) const UNTRAINED_SEED: u64 = 0x5EED;

/// One-hot error classes of both steps of every window.
pub(super) fn error_onehots(windows: &Windows) -> Vec<f32> {
    let mut out = vec![0.0f32; windows.len() * 2 * ERROR_CLASSES];
    for i in 0..windows.len() {
        for step in 0..HISTORY {
            let class = windows.targets[i * 2 * HISTORY + 2 * step] as usize;
            out[i * 2 * ERROR_CLASSES + step * ERROR_CLASSES + class] = 1.0;
        }
    }
    out
}

/// Each window's `z` averaged with the previous `k − 1` windows of its
/// trial (fewer at a trial's start); windows are in step order per trial.
pub(super) fn running_mean(z: &[f32], dim: usize, windows: &Windows, k: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; z.len()];
    let mut recent: HashMap<usize, Vec<usize>> = HashMap::new();
    for i in 0..windows.len() {
        let last = recent.entry(windows.trial[i]).or_default();
        last.push(i);
        if last.len() > k {
            last.remove(0);
        }
        for &j in last.iter() {
            for d in 0..dim {
                out[i * dim + d] += z[j * dim + d] / last.len() as f32;
            }
        }
    }
    out
}

/// Accuracy of a logistic-regression probe on row-major `features` (`dim`
/// wide) telling windows of humans whose label contains `positive` from the
/// others, trained on the windows of the trials `train_trials` marks and
/// scored on the rest. `None` when either side lacks one of the classes.
pub fn probe(
    features: &[f32],
    dim: usize,
    windows: &Windows,
    train_trials: &[bool],
    positive: &str,
) -> Option<f64> {
    let z = features;
    let z_dim = dim;
    let label = |i: usize| windows.labels[windows.trial[i]].contains(positive);
    let (train, test): (Vec<usize>, Vec<usize>) =
        (0..windows.len()).partition(|&i| train_trials[windows.trial[i]]);
    for side in [&train, &test] {
        let pos = side.iter().filter(|&&i| label(i)).count();
        if pos == 0 || pos == side.len() {
            return None;
        }
    }
    // Standardise, then full-batch gradient descent on the logistic loss.
    let mut mean = vec![0.0f64; z_dim];
    let mut sd = vec![0.0f64; z_dim];
    for &i in &train {
        for k in 0..z_dim {
            mean[k] += f64::from(z[i * z_dim + k]) / train.len() as f64;
        }
    }
    for &i in &train {
        for k in 0..z_dim {
            sd[k] += (f64::from(z[i * z_dim + k]) - mean[k]).powi(2) / train.len() as f64;
        }
    }
    let feature =
        |i: usize, k: usize| (f64::from(z[i * z_dim + k]) - mean[k]) / (sd[k].sqrt() + 1e-9);
    let mut w = vec![0.0f64; z_dim + 1];
    for _ in 0..2_000 {
        let mut g = vec![0.0f64; z_dim + 1];
        for &i in &train {
            let logit = w[z_dim] + (0..z_dim).map(|k| w[k] * feature(i, k)).sum::<f64>();
            let err = 1.0 / (1.0 + (-logit).exp()) - f64::from(u8::from(label(i)));
            for (k, gk) in g.iter_mut().take(z_dim).enumerate() {
                *gk += err * feature(i, k);
            }
            g[z_dim] += err;
        }
        for k in 0..=z_dim {
            w[k] -= 0.5 * g[k] / train.len() as f64;
        }
    }
    let correct = test
        .iter()
        .filter(|&&i| {
            let logit = w[z_dim] + (0..z_dim).map(|k| w[k] * feature(i, k)).sum::<f64>();
            (logit > 0.0) == label(i)
        })
        .count();
    Some(correct as f64 / test.len() as f64)
}

/// Metrics for the manifest.
pub fn metrics(trained: &CvaeTrained, probes: &ProbeReport) -> BTreeMap<String, f64> {
    let mut m = BTreeMap::from([
        ("initial_val_loss".to_owned(), trained.initial_val_loss),
        (
            "final_val_loss".to_owned(),
            trained.val_loss.last().copied().unwrap_or(f64::NAN),
        ),
        (
            "final_train_loss".to_owned(),
            trained.train_loss.last().copied().unwrap_or(f64::NAN),
        ),
    ]);
    for (k, v) in probes.metrics() {
        m.insert(k.to_owned(), v);
    }
    m
}
