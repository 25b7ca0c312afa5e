//! What one rollout keeps: its buffers (`n_envs × n_steps` rows each, row
//! `t · n_envs + e` for environment `e` at step `t`), the minibatch an update
//! gathers from them, and the window of recent episodes the progress reports.

use std::collections::VecDeque;

use tandem_env::Action;

use super::progress::Progress;

/// The episodes the progress's means are over.
const RECENT: usize = 100;

/// One rollout's buffers.
pub(super) struct Buffers {
    pub obs: Vec<f32>,
    pub actions: Vec<u8>,
    pub log_probs: Vec<f32>,
    pub values: Vec<f32>,
    pub rewards: Vec<f32>,
    pub dones: Vec<bool>,
    /// Each transition's discount: γ, or γ^(τ / seconds) in machine time.
    pub gammas: Vec<f32>,
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
    /// Advised actions per row (bitmasks, 0: none).
    pub advice: Vec<u8>,
    /// The actions of the step being taken, one per environment.
    pub step_actions: Vec<Action>,
}

impl Buffers {
    /// `size` rows for `n` environments of `f` features, discounted by `gamma`.
    pub fn new(size: usize, n: usize, f: usize, gamma: f32) -> Self {
        Self {
            obs: vec![0.0; size * f],
            actions: vec![0; size],
            log_probs: vec![0.0; size],
            values: vec![0.0; size],
            rewards: vec![0.0; size],
            dones: vec![false; size],
            gammas: vec![gamma; size],
            advantages: vec![0.0; size],
            returns: vec![0.0; size],
            advice: vec![0; size],
            step_actions: vec![Action::Left; n],
        }
    }

    /// What an update reads.
    pub fn rollout(&self) -> Rollout<'_> {
        Rollout {
            obs: &self.obs,
            actions: &self.actions,
            log_probs: &self.log_probs,
            advantages: &self.advantages,
            returns: &self.returns,
            advice: &self.advice,
        }
    }
}

/// What an update reads of a rollout.
#[derive(Clone, Copy)]
pub(super) struct Rollout<'a> {
    pub obs: &'a [f32],
    pub actions: &'a [u8],
    pub log_probs: &'a [f32],
    pub advantages: &'a [f32],
    pub returns: &'a [f32],
    /// Advised actions per row (bitmasks, 0: none).
    pub advice: &'a [u8],
}

/// One minibatch's rows, gathered from a rollout, and the gradients of the
/// loss for them.
pub(super) struct Batch {
    pub x: Vec<f32>,
    pub actions: Vec<u8>,
    pub log_probs: Vec<f32>,
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
    pub advice: Vec<u8>,
    pub d_logits: Vec<f32>,
    pub d_values: Vec<f32>,
}

impl Batch {
    /// Room for `b` rows of `f` features.
    pub fn new(b: usize, f: usize) -> Self {
        Self {
            x: vec![0.0; b * f],
            actions: vec![0; b],
            log_probs: vec![0.0; b],
            advantages: vec![0.0; b],
            returns: vec![0.0; b],
            advice: vec![0; b],
            d_logits: vec![0.0; b * 4],
            d_values: vec![0.0; b],
        }
    }

    /// Copies the rows `rows` of `rollout` to the batch's first rows.
    pub fn gather(&mut self, rollout: &Rollout<'_>, rows: &[usize], f: usize) {
        for (j, &i) in rows.iter().enumerate() {
            self.x[j * f..(j + 1) * f].copy_from_slice(&rollout.obs[i * f..(i + 1) * f]);
            self.actions[j] = rollout.actions[i];
            self.log_probs[j] = rollout.log_probs[i];
            self.advantages[j] = rollout.advantages[i];
            self.returns[j] = rollout.returns[i];
            self.advice[j] = rollout.advice[i];
        }
    }
}

/// The last [`RECENT`] finished episodes: return, length, success.
#[derive(Default)]
pub(super) struct Recent(VecDeque<(f32, u32, bool)>);

impl Recent {
    /// Adds a finished episode, forgetting the oldest past [`RECENT`].
    pub fn push(&mut self, episode: (f32, u32, bool)) {
        if self.0.len() == RECENT {
            self.0.pop_front();
        }
        self.0.push_back(episode);
    }

    /// Sets the progress's means (left as they are before any episode).
    pub fn report(&self, progress: &mut Progress) {
        if self.0.is_empty() {
            return;
        }
        let k = self.0.len() as f32;
        progress.mean_return = self.0.iter().map(|r| r.0).sum::<f32>() / k;
        progress.mean_length = self.0.iter().map(|r| r.1 as f32).sum::<f32>() / k;
        progress.success_rate = self.0.iter().filter(|r| r.2).count() as f32 / k;
    }
}
