//! PPO's hyper-parameters, with the defaults named and their ranges
//! checked before a run starts.

use serde::{Deserialize, Serialize};

/// PPO hyper-parameters. Defaults are the paper's Stage I values (batch 32,
/// lr 1e-3, γ 0.99, 2×64 MLP) and Stable-Baselines3's for the rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Environments stepped together.
    pub n_envs: usize,
    /// Steps per environment per rollout (rollout size `n_envs × n_steps`).
    pub n_steps: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Passes over each rollout.
    pub n_epochs: usize,
    /// Adam learning rate.
    pub learning_rate: f32,
    /// Reward discount.
    pub gamma: f32,
    /// GAE parameter.
    pub gae_lambda: f32,
    /// Ratio clip range ε.
    pub clip_range: f32,
    /// Entropy bonus coefficient.
    pub ent_coef: f32,
    /// Value-loss coefficient.
    pub vf_coef: f32,
    /// Global gradient-norm limit.
    pub max_grad_norm: f32,
    /// Normalise advantages per minibatch.
    pub normalize_advantage: bool,
    /// Hidden layer widths of actor and critic.
    pub hidden: Vec<usize>,
    /// How the learning rate changes over training.
    pub lr_schedule: LrSchedule,
    /// Rewards are multiplied by this before learning (1 in SB3). The grid's
    /// rewards reach ±400, whose value-loss gradients would otherwise swamp
    /// the policy's under the shared gradient-norm clip.
    pub reward_scale: f32,
    /// Weight of the guidance term (`guide_loss`) towards the actions the
    /// environment advises (`VecEnvironment::advice`); 0: plain PPO.
    pub guide_coef: f32,
    /// What `gamma` discounts: each step (the default, the paper's), or
    /// machine time, the semi-MDP view of options (`γ^(τ / seconds)` for a
    /// step of `τ` seconds).
    pub discount_by: DiscountBy,
}

/// The unit of discounting.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum DiscountBy {
    /// `γ` per step.
    #[default]
    Step,
    /// `γ` per `seconds` of machine time (the environment must time its
    /// steps, `VecEnvironment::durations`).
    MachineTime {
        /// Machine seconds one `γ` stands for.
        seconds: f32,
    },
}

/// Learning-rate schedules (Stable-Baselines3's constant default, or linear
/// decay to zero over the step budget, which steadies the final policy).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LrSchedule {
    /// `learning_rate` throughout.
    Constant,
    /// `learning_rate · (1 − steps / total_steps)`.
    Linear,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            n_envs: 1,
            n_steps: 2048,
            batch_size: 32,
            n_epochs: 10,
            learning_rate: 1e-3,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_range: 0.2,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            normalize_advantage: true,
            hidden: vec![64, 64],
            lr_schedule: LrSchedule::Constant,
            reward_scale: 1.0,
            guide_coef: 0.0,
            discount_by: DiscountBy::Step,
        }
    }
}

impl PpoConfig {
    /// Checks that the settings describe a run PPO can make.
    ///
    /// # Errors
    /// The first setting that makes no sense, named as in the JSON.
    pub fn validate(&self) -> Result<(), String> {
        let sizes = [
            ("n_envs", self.n_envs),
            ("n_steps", self.n_steps),
            ("batch_size", self.batch_size),
            ("n_epochs", self.n_epochs),
        ];
        if let Some((name, _)) = sizes.iter().find(|(_, v)| *v == 0) {
            return Err(format!("ppo.{name} must be positive"));
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return Err("ppo.hidden needs at least one layer, each wider than 0".to_owned());
        }
        let unit = |v: f32| v.is_finite() && (0.0..=1.0).contains(&v);
        let positive = |v: f32| v.is_finite() && v > 0.0;
        let ok = [
            ("learning_rate", positive(self.learning_rate)),
            ("gamma", unit(self.gamma)),
            ("gae_lambda", unit(self.gae_lambda)),
            ("clip_range", positive(self.clip_range)),
            ("max_grad_norm", positive(self.max_grad_norm)),
            ("reward_scale", positive(self.reward_scale)),
            ("ent_coef", self.ent_coef.is_finite()),
            ("vf_coef", self.vf_coef.is_finite()),
            ("guide_coef", self.guide_coef.is_finite()),
        ];
        match ok.iter().find(|(_, fine)| !fine) {
            Some((name, _)) => Err(format!("ppo.{name} is out of range")),
            None => Ok(()),
        }
    }
}
