//! Stage II: the cVAE from recorded trials (DESIGN §5), trained on `tch`.
//!
//! Each window is the last `n_h` steps of one trial, the window rule of
//! `tandem_models::History` (a trial's first steps are padded: no action,
//! error "none", the first state). The error is the human's angle to the
//! surrogate optimal action of the Stage I policy. Inputs get white noise
//! while training (the paper's "white noise for better training"), the grid
//! features more than the one-hot classes (see [`CvaeConfig::state_noise_std`]); the loss
//! is the reconstruction cross-entropy of every step's error and action plus
//! the KL to `N(0, I)` (or, with [`Objective::Predict`], of the trial's next
//! `n_h` steps instead of the window's own). With `balance` each epoch draws as many training
//! windows of every human label (random trials are several times longer than
//! an expert's, so unbalanced windows are mostly a random human's).

mod probe;
mod train;

use std::collections::{BTreeMap, HashMap};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tandem_env::human::GreedyPolicy;
use tandem_env::{GridConfig, HumanAction, human_action_from_index};
use tandem_models::{
    Cvae, CvaeSpec, ErrorClass, History, MAX_HISTORY, PAPER_HISTORY, WindowStep, action_class,
};

use crate::record::{StepRecord, trials};

pub use probe::{ProbeReport, encode_windows, metrics, probe};
pub use train::train_cvae;

/// The history length Stage II trains with unless told, chosen by the probe
/// sweep in docs/learning.md, "What z1 knows" (with [`Objective::Predict`] and a
/// KL weight of 0.01: 16 steps told the humans apart best of 2, 8, 16, 32).
pub const DEFAULT_HISTORY: usize = 16;

/// What the decoder is asked to produce from `z1`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// The paper's: the errors and actions of the window `z1` was encoded
    /// from, given its states.
    Reconstruct,
    /// The errors and actions of the trial's next `n_h` steps, given their
    /// states: what the window says of those steps is only who the human
    /// is, so that is what `z1` must carry. Windows without `n_h` later
    /// steps in their trial do not train.
    #[default]
    Predict,
}

/// An objective name that is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown objective {0:?}: expected reconstruct or predict")]
pub struct UnknownObjective(pub String);

impl std::str::FromStr for Objective {
    type Err = UnknownObjective;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "reconstruct" => Ok(Objective::Reconstruct),
            "predict" => Ok(Objective::Predict),
            other => Err(UnknownObjective(other.to_owned())),
        }
    }
}

/// Stage II settings (the paper's: lr 5e-4, batch 5, 70/30 split; its
/// `n_h = 2` is `history: 2`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CvaeConfig {
    /// Passes over the training windows.
    pub epochs: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Fraction of trials used for training (the rest validate).
    pub train_fraction: f64,
    /// Standard deviation of the white noise added in training to the
    /// one-hot error and action classes.
    pub noise_std: f64,
    /// Standard deviation of the white noise added in training to the grid
    /// features (the encoder's window and the decoder's states). A trial's
    /// states say which layout it is, so without it the networks learn the
    /// training trials' layouts: the validation loss rises from the second
    /// epoch, and `z1` carries the layout instead of the human. Chosen by
    /// the sweep in docs/learning.md, "What z1 knows".
    pub state_noise_std: f64,
    /// Weight of the KL term.
    pub kl_weight: f64,
    /// Seed of the split, the shuffles and the noise.
    pub seed: u64,
    /// Where libtorch trains: `cpu` (the default, and the fastest at batch
    /// 5), `cuda`, or `auto` (CUDA when a GPU is present).
    pub device: String,
    /// Steps of history per window, `n_h` (1..=64; the paper's is 2).
    pub history: usize,
    /// Draw as many training windows of every human label each epoch.
    pub balance: bool,
    /// What the decoder produces from `z1`.
    pub objective: Objective,
}

impl Default for CvaeConfig {
    fn default() -> Self {
        Self {
            epochs: 20,
            batch_size: 5,
            learning_rate: 5e-4,
            train_fraction: 0.7,
            noise_std: 0.05,
            state_noise_std: 1.0,
            // Chosen by the sweep: at 1 (the paper's) z1 collapses to almost
            // nothing under the predictive objective.
            kl_weight: 0.01,
            seed: 0,
            device: "cpu".to_owned(),
            history: DEFAULT_HISTORY,
            balance: true,
            objective: Objective::Predict,
        }
    }
}

impl CvaeConfig {
    /// The paper's Stage II: `n_h = 2`, windows as they come, the window
    /// reconstructed, the KL at full weight, one noise for every input (the
    /// default differs in all five, by measurement).
    pub fn paper() -> Self {
        let defaults = Self::default();
        Self {
            history: PAPER_HISTORY,
            balance: false,
            objective: Objective::Reconstruct,
            kl_weight: 1.0,
            state_noise_std: defaults.noise_std,
            ..defaults
        }
    }
}

/// Windows built from recorded trials.
#[derive(Debug, Clone)]
pub struct Windows {
    /// Steps per window, `n_h`.
    pub history: usize,
    /// Encoder inputs, `n × encoder_inputs`.
    pub inputs: Vec<f32>,
    /// Decoder conditions (every step's grid features), `n × n_h·F`.
    pub states: Vec<f32>,
    /// Targets: error and action class of each step, `n × 2·n_h`.
    pub targets: Vec<i64>,
    /// How many of each window's first steps are padding (a trial's start).
    pub padding: Vec<usize>,
    /// The window of the same trial ending `n_h` steps later, if any.
    pub next: Vec<Option<usize>>,
    /// Index of each window's trial in `trials`.
    pub trial: Vec<usize>,
    /// Trial identifiers.
    pub trials: Vec<String>,
    /// Human label of each trial.
    pub labels: Vec<String>,
}

impl Windows {
    /// Number of windows.
    pub fn len(&self) -> usize {
        self.trial.len()
    }

    /// Whether there are no windows.
    pub fn is_empty(&self) -> bool {
        self.trial.is_empty()
    }

    /// Adds `window`, whose encoder input is `row` and first `padding`
    /// steps padding, of trial number `trial`.
    fn push(&mut self, row: &[f32], window: &[WindowStep], padding: usize, trial: usize) {
        self.inputs.extend_from_slice(row);
        for s in window {
            self.states.extend_from_slice(&s.features);
        }
        for s in window {
            self.targets.push(s.error.index() as i64);
            self.targets.push(action_class(s.human) as i64);
        }
        self.padding.push(padding);
        self.trial.push(trial);
    }

    /// The error class of step `step` (0 = oldest) of window `i`.
    pub fn error(&self, i: usize, step: usize) -> ErrorClass {
        let class = self.targets[i * 2 * self.history + 2 * step] as usize;
        ErrorClass::from_index(class).unwrap_or(ErrorClass::NoAction)
    }

    /// The distinct human labels of the trials (sorted), and each window's
    /// index among them.
    pub fn classes(&self) -> (Vec<String>, Vec<usize>) {
        let mut classes = self.labels.clone();
        classes.sort();
        classes.dedup();
        let index: BTreeMap<&str, usize> = classes
            .iter()
            .enumerate()
            .map(|(k, c)| (c.as_str(), k))
            .collect();
        let of = self
            .trial
            .iter()
            .map(|&t| index[self.labels[t].as_str()])
            .collect();
        (classes, of)
    }

    /// The action class (0 none, `a + 1`) of step `step` of window `i`.
    pub fn action(&self, i: usize, step: usize) -> usize {
        self.targets[i * 2 * self.history + 2 * step + 1] as usize
    }
}

/// Errors of Stage II.
#[derive(Debug, thiserror::Error)]
pub enum CvaeError {
    /// A record does not fit the grid or is malformed.
    #[error("record {index} (trial {trial}): {message}")]
    BadRecord {
        /// Line index.
        index: usize,
        /// Its trial.
        trial: String,
        /// What is wrong.
        message: String,
    },
    /// The device is unknown or absent.
    #[error("device {0:?}: expected cpu, cuda (with a GPU present) or auto")]
    Device(String),
    /// The history length is out of range.
    #[error("history {0}: expected 1..={MAX_HISTORY} steps")]
    History(usize),
    /// The windows were built for another history than the configuration's.
    #[error("the windows hold {windows} steps, the configuration asks for {config}")]
    HistoryMismatch {
        /// The configuration's history.
        config: usize,
        /// The windows'.
        windows: usize,
    },
    /// No training or no validation window has the steps its objective
    /// decodes (trials shorter than `n_h + 1` steps, with `predict`).
    #[error(
        "no training or no validation window has a later window of its trial to predict: record longer trials or shorten the history"
    )]
    NoPairs,
    /// Too little data to split into training and validation trials.
    #[error("need at least 2 trials to split into training and validation, got {0}")]
    TooFewTrials(usize),
    /// libtorch failed.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

/// The human's action of record `r` (number `index`), once the record is
/// checked to fit `grid`.
fn checked_human(
    grid: &GridConfig,
    index: usize,
    r: &StepRecord,
) -> Result<HumanAction, CvaeError> {
    let bad = |message: String| CvaeError::BadRecord {
        index,
        trial: r.trial.clone(),
        message,
    };
    if r.s3.len() != grid.cells()
        || r.pos[0] >= grid.n_c
        || r.pos[1] >= grid.n_r
        || r.payload > grid.p_max
    {
        return Err(bad(
            "the state does not fit the grid configuration".to_owned()
        ));
    }
    human_action_from_index(i64::from(r.a_h)).map_err(|e| bad(e.to_string()))
}

/// Builds the windows of `history` steps, labelling errors with the
/// surrogate's greedy action.
///
/// # Errors
/// [`CvaeError::BadRecord`] for records that do not fit `grid`,
/// [`CvaeError::History`] for a history out of range.
pub fn build_windows(
    grid: &GridConfig,
    records: &[StepRecord],
    surrogate: &mut dyn GreedyPolicy,
    history: usize,
) -> Result<Windows, CvaeError> {
    if !(1..=MAX_HISTORY).contains(&history) {
        return Err(CvaeError::History(history));
    }
    let spec = CvaeSpec::with_history(grid, history);
    let f = grid.feature_len();
    let trial_ids = trials(records);
    let trial_index: HashMap<&str, usize> = trial_ids
        .iter()
        .enumerate()
        .map(|(i, t)| (t.as_str(), i))
        .collect();
    let mut labels = vec![String::new(); trial_ids.len()];
    let mut histories = vec![History::new(history); trial_ids.len()];
    let mut by_trial: Vec<Vec<usize>> = vec![Vec::new(); trial_ids.len()];
    let cvae = Cvae::new(spec.clone(), &mut ChaCha8Rng::seed_from_u64(0));
    let mut out = Windows {
        history,
        inputs: Vec::new(),
        states: Vec::new(),
        targets: Vec::new(),
        padding: Vec::new(),
        next: Vec::new(),
        trial: Vec::new(),
        trials: trial_ids.clone(),
        labels: Vec::new(),
    };
    let mut row = vec![0.0; spec.encoder_inputs()];
    for (index, r) in records.iter().enumerate() {
        let human = checked_human(grid, index, r)?;
        let mut features = vec![0.0; f];
        r.observation().write_features(grid, &mut features);
        let surrogate_action = surrogate.greedy(&features);
        let t = trial_index[r.trial.as_str()];
        labels[t] = r.human.clone();
        let trial_history = &mut histories[t];
        trial_history.push(WindowStep {
            error: ErrorClass::of(human, surrogate_action),
            human,
            features,
        });
        let window = trial_history
            .window()
            .unwrap_or_else(|| unreachable!("a step was just pushed"));
        cvae.write_window(&window, &mut row);
        by_trial[t].push(out.len());
        out.push(&row, &window, trial_history.padding(), t);
    }
    out.next = vec![None; out.trial.len()];
    for indices in &by_trial {
        for (&i, &later) in indices.iter().zip(indices.iter().skip(history)) {
            out.next[i] = Some(later);
        }
    }
    out.labels = labels;
    Ok(out)
}

/// The outcome of Stage II.
#[derive(Debug, Clone)]
pub struct CvaeTrained {
    /// The trained cVAE (fused layout, ready to save and encode).
    pub cvae: Cvae,
    /// Validation loss before training.
    pub initial_val_loss: f64,
    /// Training loss per epoch.
    pub train_loss: Vec<f64>,
    /// Validation loss per epoch.
    pub val_loss: Vec<f64>,
    /// Which trials trained (`true`) or validated.
    pub train_trials: Vec<bool>,
}

#[cfg(test)]
mod tests {
    use tandem_env::Action;
    use tandem_env::human::Preset;

    use super::*;
    use crate::record::record_manual;

    /// A surrogate that always says "left".
    struct Left;

    impl GreedyPolicy for Left {
        fn greedy(&mut self, _features: &[f32]) -> Action {
            Action::Left
        }
    }

    #[test]
    fn windows_know_their_padding_and_the_window_n_h_steps_later() {
        let grid = GridConfig::default();
        let mut records = Vec::new();
        for (preset, seed) in [(Preset::Expert, 3), (Preset::Random, 4)] {
            records.extend(record_manual(
                &grid,
                preset.build().as_mut(),
                preset.name(),
                1,
                seed,
                None,
            ));
        }
        let windows = build_windows(&grid, &records, &mut Left, 3).unwrap();
        assert_eq!(windows.len(), records.len());
        assert_eq!(windows.classes().0, ["expert", "random"]);
        for t in 0..2 {
            let own: Vec<usize> = (0..windows.len())
                .filter(|&i| windows.trial[i] == t)
                .collect();
            assert_eq!(&windows.padding[own[0]..own[0] + 3], [2, 1, 0]);
            for (k, &i) in own.iter().enumerate() {
                assert_eq!(
                    windows.next[i],
                    own.get(k + 3).copied(),
                    "trial {t}, step {k}"
                );
            }
        }
        assert!(matches!(
            build_windows(&grid, &records, &mut Left, 65),
            Err(CvaeError::History(65))
        ));
        assert_eq!("predict".parse(), Ok(Objective::Predict));
        assert!("forecast".parse::<Objective>().is_err());
    }
}
