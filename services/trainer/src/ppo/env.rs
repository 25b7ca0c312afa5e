//! What PPO needs of a vectorised environment, so the same algorithm trains
//! the grid world (Stage I) and the shared-autonomy MDP (Stage III).

use tandem_env::{Action, VecEnv};

/// A batch of environments with auto-reset and contiguous outputs.
pub trait VecEnvironment {
    /// Number of environments.
    fn num_envs(&self) -> usize;
    /// Length of one observation row.
    fn feature_len(&self) -> usize;
    /// Current observations, `num_envs × feature_len`.
    fn features(&self) -> &[f32];
    /// Steps every environment.
    fn step(&mut self, actions: &[Action]);
    /// Rewards of the latest step.
    fn rewards(&self) -> &[f32];
    /// Which environments terminated in the latest step.
    fn terminated(&self) -> &[bool];
    /// Which environments were truncated in the latest step.
    fn truncated(&self) -> &[bool];
    /// Last observations of the episodes that just ended.
    fn terminal_features(&self) -> &[f32];
    /// Return, length and success of the episode that just ended in env `i`.
    fn finished_episode(&self, i: usize) -> (f32, u32, bool);
    /// The actions advised for the current observations, one bitmask per
    /// environment (bit `k`: action `k`; `0`: no advice), for PPO's guidance
    /// term; `None` (the default) when the environment gives no advice.
    fn advice(&self) -> Option<&[u8]> {
        None
    }
    /// Machine seconds of the latest step per environment (its options'
    /// duration), for a semi-MDP discount; `None` (the default) when the
    /// environment does not time its steps.
    fn durations(&self) -> Option<&[f32]> {
        None
    }
}

impl VecEnvironment for VecEnv {
    fn num_envs(&self) -> usize {
        self.len()
    }
    fn feature_len(&self) -> usize {
        VecEnv::feature_len(self)
    }
    fn features(&self) -> &[f32] {
        VecEnv::features(self)
    }
    fn step(&mut self, actions: &[Action]) {
        VecEnv::step(self, actions);
    }
    fn rewards(&self) -> &[f32] {
        VecEnv::rewards(self)
    }
    fn terminated(&self) -> &[bool] {
        VecEnv::terminated(self)
    }
    fn truncated(&self) -> &[bool] {
        VecEnv::truncated(self)
    }
    fn terminal_features(&self) -> &[f32] {
        VecEnv::terminal_features(self)
    }
    fn finished_episode(&self, i: usize) -> (f32, u32, bool) {
        (
            self.episode_returns()[i],
            self.episode_lengths()[i],
            self.episode_successes()[i],
        )
    }
    fn durations(&self) -> Option<&[f32]> {
        VecEnv::durations(self)
    }
}
