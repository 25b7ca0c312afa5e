//! What the trained encoder knows (DESIGN §5): a probe of who the human is
//! (one class per human label, the four presets in the reproduction) read
//! from `z1`, scored by **balanced** accuracy on held-out trials, beside
//! three references — an untrained encoder of the same shape, the raw
//! window, and a likelihood-ratio classifier that knows the presets'
//! definitions (the best any encoder of that history could do).
//!
//! Balanced accuracy is the mean of the per-class recalls: human types differ
//! in trial length (a random human's trial is several times an expert's), so
//! plain accuracy rewards the majority guess. The probe itself is a
//! multinomial logistic regression fitted on the training trials' windows
//! with class weights that make every class count alike.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_env::Action;
use tandem_env::human::Preset;
use tandem_models::{ACTION_CLASSES, Cvae, ERROR_CLASSES, ErrorClass};

use super::*;

/// Seed of the untrained reference encoder.
pub(crate) const UNTRAINED_SEED: u64 = 0x5EED;

/// Passes of full-batch gradient descent the probe's regression takes.
const PROBE_ITERATIONS: usize = 1_000;

/// `z1` (the encoder's mean) of every window, row-major `n × z_dim`.
pub fn encode_windows(cvae: &mut Cvae, windows: &Windows) -> Vec<f32> {
    let mut z = vec![0.0f32; windows.len() * cvae.spec().z_dim];
    cvae.encode_batch(&windows.inputs, windows.len(), &mut z);
    z
}

/// The probe's balanced accuracy on the trained encoder's `z1` and on its
/// three references, all on the same held-out trials.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbeReport {
    /// The classes told apart (human labels, sorted).
    pub classes: Vec<String>,
    /// Held-out windows scored.
    pub held_out_windows: usize,
    /// On the trained encoder's `z1`.
    pub trained: Option<f64>,
    /// On the `z1` of an untrained encoder of the same shape.
    pub untrained: Option<f64>,
    /// On the raw window's error and action classes (one-hot, every step).
    pub raw_window: Option<f64>,
    /// The likelihood-ratio classifier over the window's error classes with
    /// the presets' definitions; `None` when a label is not a preset.
    pub likelihood_ratio: Option<f64>,
}

impl ProbeReport {
    /// Probes who the human is from the trained encoder and the references,
    /// fitted on `trained.train_trials` and scored on the other trials.
    pub fn new(trained: &mut CvaeTrained, windows: &Windows) -> Self {
        let z_dim = trained.cvae.spec().z_dim;
        let split = &trained.train_trials;
        let z = encode_windows(&mut trained.cvae, windows);
        let mut fresh = Cvae::new(
            trained.cvae.spec().clone(),
            &mut ChaCha8Rng::seed_from_u64(UNTRAINED_SEED),
        );
        let untrained = encode_windows(&mut fresh, windows);
        let raw_dim = windows.history * (ERROR_CLASSES + ACTION_CLASSES);
        let held_out = (0..windows.len())
            .filter(|&i| !split[windows.trial[i]])
            .count();
        Self {
            classes: windows.classes().0,
            held_out_windows: held_out,
            trained: probe(&z, z_dim, windows, split),
            untrained: probe(&untrained, z_dim, windows, split),
            raw_window: probe(&raw_window(windows), raw_dim, windows, split),
            likelihood_ratio: likelihood_ratio(windows, split),
        }
    }

    /// The manifest's metric names and values (absent probes left out).
    pub fn metrics(&self) -> Vec<(&'static str, f64)> {
        [
            ("probe_balanced_accuracy", self.trained),
            ("probe_untrained", self.untrained),
            ("probe_raw_window", self.raw_window),
            ("probe_likelihood_ratio", self.likelihood_ratio),
        ]
        .into_iter()
        .filter_map(|(k, v)| v.map(|v| (k, v)))
        .collect()
    }
}

/// One-hot error and action classes of every step of every window.
fn raw_window(windows: &Windows) -> Vec<f32> {
    let width = ERROR_CLASSES + ACTION_CLASSES;
    let dim = windows.history * width;
    let mut out = vec![0.0f32; windows.len() * dim];
    for i in 0..windows.len() {
        for step in 0..windows.history {
            let row = &mut out[i * dim + step * width..i * dim + (step + 1) * width];
            row[windows.error(i, step).index()] = 1.0;
            row[ERROR_CLASSES + windows.action(i, step)] = 1.0;
        }
    }
    out
}

/// Mean per-class recall of `predicted` against `truth` over `windows`;
/// `None` when a class has no window there.
fn balanced_accuracy(
    truth: &[usize],
    predicted: impl Fn(usize) -> usize,
    windows: &[usize],
    classes: usize,
) -> Option<f64> {
    let mut seen = vec![0usize; classes];
    let mut right = vec![0usize; classes];
    for &i in windows {
        seen[truth[i]] += 1;
        if predicted(i) == truth[i] {
            right[truth[i]] += 1;
        }
    }
    if seen.contains(&0) {
        return None;
    }
    let recall: f64 = right
        .iter()
        .zip(&seen)
        .map(|(&r, &n)| r as f64 / n as f64)
        .sum();
    Some(recall / classes as f64)
}

/// Each feature's mean and inverse spread over some rows, to standardise
/// rows with.
struct Standardiser<'a> {
    features: &'a [f32],
    dim: usize,
    mean: Vec<f64>,
    scale: Vec<f64>,
}

impl<'a> Standardiser<'a> {
    /// Fitted on rows `rows` of row-major `features` (`dim` wide).
    fn fit(features: &'a [f32], dim: usize, rows: &[usize]) -> Self {
        let mut mean = vec![0.0f64; dim];
        let mut var = vec![0.0f64; dim];
        for &i in rows {
            for d in 0..dim {
                mean[d] += f64::from(features[i * dim + d]);
            }
        }
        mean.iter_mut().for_each(|m| *m /= rows.len() as f64);
        for &i in rows {
            for d in 0..dim {
                var[d] += (f64::from(features[i * dim + d]) - mean[d]).powi(2);
            }
        }
        let scale = var
            .iter()
            .map(|v| 1.0 / ((v / rows.len() as f64).sqrt() + 1e-9))
            .collect();
        Self {
            features,
            dim,
            mean,
            scale,
        }
    }

    /// Row `i`, standardised.
    fn row(&self, i: usize) -> Vec<f64> {
        (0..self.dim)
            .map(|d| (f64::from(self.features[i * self.dim + d]) - self.mean[d]) * self.scale[d])
            .collect()
    }
}

/// A multinomial logistic regression over `k` classes of `dim` features:
/// `w` is `k × (dim + 1)`, the last column the bias.
struct Logistic {
    k: usize,
    dim: usize,
    w: Vec<f64>,
}

impl Logistic {
    /// Fitted by [`PROBE_ITERATIONS`] steps of full-batch gradient descent
    /// on `rows`, of classes `class`, each weighing as its class's `weight`.
    fn fit(k: usize, dim: usize, rows: &[Vec<f64>], class: &[usize], weight: &[f64]) -> Self {
        let mut model = Self {
            k,
            dim,
            w: vec![0.0f64; k * (dim + 1)],
        };
        let mut grad = vec![0.0f64; model.w.len()];
        for _ in 0..PROBE_ITERATIONS {
            grad.fill(0.0);
            for (x, &truth) in rows.iter().zip(class) {
                let l = model.logits(x);
                let max = l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let exp: Vec<f64> = l.iter().map(|v| (v - max).exp()).collect();
                let sum: f64 = exp.iter().sum();
                for c in 0..k {
                    let err = (exp[c] / sum - f64::from(u8::from(c == truth))) * weight[truth];
                    let g = &mut grad[c * (dim + 1)..(c + 1) * (dim + 1)];
                    for (gd, xd) in g.iter_mut().zip(x) {
                        *gd += err * xd;
                    }
                    g[dim] += err;
                }
            }
            for (wi, gi) in model.w.iter_mut().zip(&grad) {
                *wi -= 0.5 * gi / rows.len() as f64;
            }
        }
        model
    }

    fn logits(&self, x: &[f64]) -> Vec<f64> {
        let dim = self.dim;
        (0..self.k)
            .map(|c| {
                let wc = &self.w[c * (dim + 1)..(c + 1) * (dim + 1)];
                wc[dim] + x.iter().zip(wc).map(|(a, b)| a * b).sum::<f64>()
            })
            .collect()
    }

    /// The most likely class of `x`.
    fn predict(&self, x: &[f64]) -> usize {
        let l = self.logits(x);
        (0..self.k)
            .max_by(|&a, &b| l[a].total_cmp(&l[b]))
            .unwrap_or_default()
    }
}

/// Balanced accuracy of a class-weighted multinomial logistic regression on
/// row-major `features` (`dim` wide) telling the windows' human labels
/// apart, fitted on the windows of the trials `train_trials` marks and
/// scored on the rest. `None` with fewer than two labels or a label missing
/// from either side.
pub fn probe(
    features: &[f32],
    dim: usize,
    windows: &Windows,
    train_trials: &[bool],
) -> Option<f64> {
    let (classes, truth) = windows.classes();
    let k = classes.len();
    if k < 2 {
        return None;
    }
    let (train, test): (Vec<usize>, Vec<usize>) =
        (0..windows.len()).partition(|&i| train_trials[windows.trial[i]]);
    let mut per_class = vec![0usize; k];
    for &i in &train {
        per_class[truth[i]] += 1;
    }
    if per_class.contains(&0) {
        return None;
    }
    // Standardised on the training windows.
    let standard = Standardiser::fit(features, dim, &train);
    let rows: Vec<Vec<f64>> = train.iter().map(|&i| standard.row(i)).collect();
    let class: Vec<usize> = train.iter().map(|&i| truth[i]).collect();
    // Every class weighs alike: a window's weight is 1 / (k · its class's
    // share of the training windows).
    let weight: Vec<f64> = per_class
        .iter()
        .map(|&n| train.len() as f64 / (k as f64 * n as f64))
        .collect();
    let model = Logistic::fit(k, dim, &rows, &class, &weight);
    balanced_accuracy(&truth, |i| model.predict(&standard.row(i)), &test, k)
}

/// How the exact planner's action (which the expert-based presets follow)
/// lies to the surrogate's (against which the errors are measured): the
/// shares of aligned, perpendicular and opposite, read off the training
/// trials of the human labelled `expert`, whose every action is the
/// planner's (one pseudo-count each; all aligned without such trials).
fn planner_offsets(windows: &Windows, train_trials: &[bool]) -> [f64; 3] {
    let mut counts = [1.0f64; 3];
    let mut any = false;
    let last = windows.history - 1;
    for i in 0..windows.len() {
        let t = windows.trial[i];
        if train_trials[t] && windows.labels[t] == Preset::Expert.name() {
            if let Some(k) = [
                ErrorClass::Aligned,
                ErrorClass::Perpendicular,
                ErrorClass::Opposite,
            ]
            .iter()
            .position(|&e| e == windows.error(i, last))
            {
                counts[k] += 1.0;
                any = true;
            }
        }
    }
    if !any {
        return [1.0, 0.0, 0.0];
    }
    let total: f64 = counts.iter().sum();
    counts.map(|c| c / total)
}

/// The probability of an error class (against the surrogate) under
/// `preset`'s definition ([`Preset::proposal_probability`]), with the
/// planner's action at each of the three offsets from the surrogate's in
/// the shares `offsets` (every direction is alike by symmetry, so the
/// surrogate's action is taken to be `Left`).
fn class_probability(preset: Preset, class: ErrorClass, offsets: &[f64; 3]) -> f64 {
    let surrogate = Action::Left;
    [Action::Left, Action::Front, Action::Right]
        .into_iter()
        .zip(offsets)
        .map(|(planner, share)| {
            let p: f64 = std::iter::once(None)
                .chain(Action::ALL.map(Some))
                .filter(|&a| ErrorClass::of(a, surrogate) == class)
                .map(|a| preset.proposal_probability(a, Some(planner)))
                .sum();
            share * p
        })
        .sum()
}

/// Balanced accuracy of the likelihood-ratio classifier: each held-out
/// window goes to the preset under whose definition its (unpadded) error
/// classes are likeliest, with equal priors. `None` when a label is not a
/// preset's name or a preset is missing from the held-out trials.
fn likelihood_ratio(windows: &Windows, train_trials: &[bool]) -> Option<f64> {
    let (classes, truth) = windows.classes();
    let presets: Vec<Preset> = classes
        .iter()
        .map(|c| c.parse().ok())
        .collect::<Option<_>>()?;
    let offsets = planner_offsets(windows, train_trials);
    let log_p: Vec<[f64; ERROR_CLASSES]> = presets
        .iter()
        .map(|&p| ErrorClass::ALL.map(|e| class_probability(p, e, &offsets).max(1e-12).ln()))
        .collect();
    let test: Vec<usize> = (0..windows.len())
        .filter(|&i| !train_trials[windows.trial[i]])
        .collect();
    let predict = |i: usize| {
        let score = |k: usize| -> f64 {
            (windows.padding[i]..windows.history)
                .map(|step| log_p[k][windows.error(i, step).index()])
                .sum()
        };
        (0..presets.len())
            .max_by(|&a, &b| score(a).total_cmp(&score(b)).then(b.cmp(&a)))
            .unwrap_or_default()
    };
    balanced_accuracy(&truth, predict, &test, presets.len())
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
        ("history".to_owned(), trained.cvae.spec().history as f64),
    ]);
    for (k, v) in probes.metrics() {
        m.insert(k.to_owned(), v);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_class_probabilities_follow_each_presets_definition() {
        let aligned = [1.0, 0.0, 0.0];
        let p = |preset, class| class_probability(preset, class, &aligned);
        for preset in Preset::ALL {
            let total: f64 = ErrorClass::ALL.iter().map(|&e| p(preset, e)).sum();
            assert!((total - 1.0).abs() < 1e-12, "{preset}: {total}");
        }
        // Medium: idle 0.2, then half the time a uniformly perturbed action.
        assert!((p(Preset::Medium, ErrorClass::NoAction) - 0.2).abs() < 1e-12);
        assert!((p(Preset::Medium, ErrorClass::Aligned) - 0.8 * 0.625).abs() < 1e-12);
        assert!((p(Preset::Medium, ErrorClass::Perpendicular) - 0.8 * 0.25).abs() < 1e-12);
        // Random: idle 0.3, then uniform.
        assert!((p(Preset::Random, ErrorClass::Opposite) - 0.7 * 0.25).abs() < 1e-12);
        assert_eq!(p(Preset::Expert, ErrorClass::Opposite), 0.0);
        // Where the planner's action is perpendicular to the surrogate's, the
        // expert's action shows as a 90° error, and the random human's
        // errors do not move.
        let tied = [0.0, 1.0, 0.0];
        let q = |preset, class| class_probability(preset, class, &tied);
        assert!((q(Preset::Expert, ErrorClass::Perpendicular) - 0.8).abs() < 1e-12);
        assert_eq!(
            q(Preset::Random, ErrorClass::Aligned),
            p(Preset::Random, ErrorClass::Aligned)
        );
    }

    #[test]
    fn balanced_accuracy_is_the_mean_recall_not_the_share_right() {
        // Nine windows of class 0, one of class 1; always guessing 0 is 90 %
        // right but tells nothing: balanced accuracy 0.5.
        let truth = [0, 0, 0, 0, 0, 0, 0, 0, 0, 1];
        let all: Vec<usize> = (0..10).collect();
        assert_eq!(balanced_accuracy(&truth, |_| 0, &all, 2), Some(0.5));
        assert_eq!(balanced_accuracy(&truth, |i| truth[i], &all, 2), Some(1.0));
        assert_eq!(balanced_accuracy(&truth, |_| 0, &all[..9], 2), None);
    }
}
