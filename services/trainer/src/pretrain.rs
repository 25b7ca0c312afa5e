//! Stage I, pre-training: PPO on the grid world with layouts sampled every
//! episode. The result is the surrogate optimal policy `π_RP`.

use std::collections::HashSet;
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use tandem_env::arm::{MachineConfig, Site};
use tandem_env::{Action, GridConfig, GuardRule, VecEnv};
use tandem_models::{ActorCritic, Policy};

use crate::eval::{EvalSet, EvalSummary, distinct_layouts, evaluate};
use crate::ppo::{DiscountBy, LrSchedule, Ppo, PpoConfig, Progress};

/// Stage I settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PretrainConfig {
    /// The grid world.
    pub grid: GridConfig,
    /// PPO hyper-parameters.
    pub ppo: PpoConfig,
    /// Environment steps to train for.
    pub steps: u64,
    /// Seed of layouts, initialisation and sampling.
    pub seed: u64,
    /// Held-out layouts for the final evaluation.
    pub eval_layouts: usize,
    /// Seed of the held-out layouts.
    pub eval_seed: u64,
    /// Validate the greedy policy every this many updates (0: never) on
    /// `validation_layouts` layouts, keeping the best network — SB3's
    /// `EvalCallback` with best-model saving. Validation layouts come from
    /// another seed than the held-out test layouts.
    pub validate_every: u32,
    /// Layouts of each validation.
    pub validation_layouts: usize,
    /// The machine that times each step when `ppo.discount_by` is machine
    /// time (the semi-MDP view of options).
    pub machine: MachineConfig,
}

impl Default for PretrainConfig {
    /// The paper's hyper-parameters; the rollout of 2048 samples per update is
    /// gathered from 8 environments × 256 steps (batched inference) rather
    /// than SB3's 1 × 2048, the learning rate decays linearly, and rewards are
    /// scaled by 0.01 for learning (scores stay in grid units): together they
    /// make the shipped greedy policy near-optimal on held-out layouts.
    fn default() -> Self {
        Self {
            grid: GridConfig::default(),
            ppo: PpoConfig {
                n_envs: 8,
                n_steps: 256,
                lr_schedule: LrSchedule::Linear,
                reward_scale: 0.01,
                ..PpoConfig::default()
            },
            steps: 1_000_000,
            seed: 0,
            eval_layouts: 200,
            eval_seed: 1_000_003,
            validate_every: 10,
            validation_layouts: 100,
            machine: MachineConfig::default(),
        }
    }
}

impl PretrainConfig {
    /// The machine on the grid, where learning discounts by machine time
    /// (`None` for the per-step default).
    ///
    /// # Errors
    /// Why the discount or the machine cannot be used.
    pub fn timing(&self) -> Result<Option<Site>, String> {
        match self.ppo.discount_by {
            DiscountBy::Step => Ok(None),
            DiscountBy::MachineTime { seconds } if seconds.is_finite() && seconds > 0.0 => {
                Site::new(&self.grid, self.machine)
                    .map(Some)
                    .map_err(|e| format!("machine: {e}"))
            }
            DiscountBy::MachineTime { seconds } => Err(format!(
                "ppo.discount_by.machine_time.seconds must be positive, not {seconds}"
            )),
        }
    }
}

/// The outcome of Stage I.
#[derive(Debug, Clone)]
pub struct Pretrained {
    /// The trained network.
    pub net: ActorCritic,
    /// Progress after the last update.
    pub progress: Progress,
    /// Greedy evaluation on held-out layouts.
    pub eval: EvalSummary,
    /// Layouts held out of training (test and validation).
    pub held_out: usize,
    /// Progress after every update.
    pub curve: Vec<Progress>,
}

/// Runs Stage I. `on_update` sees progress after every PPO update and returns
/// `false` to stop early.
pub fn pretrain(
    config: &PretrainConfig,
    mut on_update: impl FnMut(&Progress) -> bool,
) -> Pretrained {
    // Test and validation layouts are drawn first and never trained on.
    let test = EvalSet::new(
        &config.grid,
        distinct_layouts(&config.grid, config.eval_layouts, config.eval_seed),
    );
    let validation = EvalSet::new(
        &config.grid,
        distinct_layouts(
            &config.grid,
            config.validation_layouts,
            config.eval_seed + 1,
        ),
    );
    let held_out: HashSet<Vec<u8>> = test
        .layouts()
        .iter()
        .chain(validation.layouts())
        .map(|l| l.trees().to_vec())
        .collect();
    let held_out_count = held_out.len();
    let mut env = VecEnv::new(config.grid, config.ppo.n_envs, config.seed);
    env.exclude_layouts(Arc::new(held_out));
    // Validated by whoever built the configuration (job request, CLI).
    if let Ok(Some(site)) = config.timing() {
        env.time_options(site);
    }
    let mut ppo = Ppo::new(config.ppo.clone(), config.grid.feature_len(), config.seed);
    let mut best: Option<(f64, f64, ActorCritic)> = None;
    let mut updates = 0u32;
    let mut curve = Vec::new();
    let progress = ppo.learn(&mut env, config.steps, |p, net| {
        updates += 1;
        curve.push(p.clone());
        let last = p.steps >= p.total_steps;
        if config.validate_every > 0 && (updates % config.validate_every == 0 || last) {
            let summary = evaluate(&mut GreedyNet::new(net), &validation, GuardRule::Greedy);
            let score = (summary.success_rate, summary.return_ratio);
            tracing::info!(
                steps = p.steps,
                success_rate = score.0,
                return_ratio = score.1,
                "validation"
            );
            if best
                .as_ref()
                .is_none_or(|(s, r, _)| (score.0, score.1) > (*s, *r))
            {
                best = Some((score.0, score.1, net.clone()));
            }
        }
        on_update(p)
    });
    let net = best.map_or_else(|| ppo.net().clone(), |(_, _, net)| net);
    let eval = evaluate(&mut GreedyNet::new(&net), &test, GuardRule::Greedy);
    Pretrained {
        net,
        progress,
        eval,
        held_out: held_out_count,
        curve,
    }
}

/// Greedy inference on a network without a manifest.
struct GreedyNet<'a> {
    net: &'a ActorCritic,
    tape: tandem_models::fused::Tape,
}

impl<'a> GreedyNet<'a> {
    fn new(net: &'a ActorCritic) -> Self {
        Self {
            net,
            tape: tandem_models::fused::Tape::default(),
        }
    }
}

impl tandem_env::human::GreedyPolicy for GreedyNet<'_> {
    fn greedy(&mut self, features: &[f32]) -> Action {
        Action::ALL[self.net.greedy(features, &mut self.tape)]
    }

    fn preference(&mut self, features: &[f32]) -> [f32; 4] {
        let logits = self
            .net
            .actor()
            .forward(self.net.params(), features, 1, &mut self.tape);
        std::array::from_fn(|i| logits[i])
    }
}

/// Evaluates a saved policy under `rule` (used by `tandem eval`).
pub fn evaluate_policy(
    policy: &mut Policy,
    grid: &GridConfig,
    layouts: usize,
    seed: u64,
    rule: GuardRule,
) -> EvalSummary {
    let set = EvalSet::new(grid, distinct_layouts(grid, layouts, seed));
    evaluate(policy, &set, rule)
}

/// The Stage I configuration a policy was trained with, read from its
/// manifest.
///
/// # Errors
/// The manifest's training section is not a Stage I configuration.
pub fn trained_config(policy: &Policy) -> Result<PretrainConfig, serde_json::Error> {
    serde_json::from_value(policy.manifest().training.clone())
}
