//! Proximal Policy Optimisation, as Stable-Baselines3 implements it, on the
//! fused engine. It reads top to bottom like the algorithm (the configuration,
//! with the defaults named, is in `config`): rollout, advantages, update, logging.
//!
//! PPO here is the real thing: the clipped surrogate against stored old
//! log-probabilities, GAE(λ), a value loss, an entropy bonus, global grad-norm
//! clipping, advantage normalisation, and several epochs of shuffled
//! minibatches over each rollout; truncated episodes are bootstrapped with the
//! value of their last observation.

mod config;
mod env;
mod gae;
mod loss;

use std::collections::VecDeque;
use std::time::Instant;

use rand::seq::SliceRandom;
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tandem_env::Action;
use tandem_models::fused::{Adam, AdamConfig, Tape};
use tandem_models::{ActorCritic, ActorCriticSpec};

pub use config::{DiscountBy, LrSchedule, PpoConfig};
pub use env::VecEnvironment;
pub use gae::{Discount, gae};
pub use loss::{
    LossConfig, LossStats, Minibatch, clip_grad_norm, guide_loss, log_softmax, normalize, ppo_loss,
};

/// Training progress after each update.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Progress {
    /// Environment steps so far.
    pub steps: u64,
    /// The step budget.
    pub total_steps: u64,
    /// Wall-clock seconds since training started.
    pub wall_s: f64,
    /// Sample processing rate: steps (rollout and SGD included) per second.
    pub spr: f64,
    /// Episodes finished so far.
    pub episodes: u64,
    /// Mean return of the last 100 episodes.
    pub mean_return: f32,
    /// Success rate of the last 100 episodes.
    pub success_rate: f32,
    /// Mean length of the last 100 episodes.
    pub mean_length: f32,
    /// Mean loss terms over the latest update.
    pub loss: LossStats,
}

/// A PPO learner: the network, its optimiser, and the rollout buffers.
pub struct Ppo {
    config: PpoConfig,
    net: ActorCritic,
    adam: Adam,
    rng: ChaCha8Rng,
    grads: Vec<f32>,
    actor_tape: Tape,
    critic_tape: Tape,
}

impl Ppo {
    /// A learner with a fresh network for `inputs` features, seeded.
    pub fn new(config: PpoConfig, inputs: usize, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let spec = ActorCriticSpec {
            inputs,
            hidden: config.hidden.clone(),
            actions: 4,
        };
        let net = ActorCritic::new(spec, &mut rng);
        Self::with_net(config, net, rng)
    }

    /// A learner continuing from an existing network.
    pub fn with_net(config: PpoConfig, net: ActorCritic, rng: ChaCha8Rng) -> Self {
        let adam = Adam::new(
            AdamConfig {
                lr: config.learning_rate,
                ..AdamConfig::default()
            },
            net.params().len(),
        );
        let grads = vec![0.0; net.params().len()];
        Self {
            config,
            net,
            adam,
            rng,
            grads,
            actor_tape: Tape::default(),
            critic_tape: Tape::default(),
        }
    }

    /// The network.
    pub fn net(&self) -> &ActorCritic {
        &self.net
    }

    /// The configuration.
    pub fn config(&self) -> &PpoConfig {
        &self.config
    }

    /// Trains for `total_steps` environment steps (rounded up to whole
    /// rollouts), calling `on_update` after each update. `on_update` returns
    /// `false` to stop early (cancellation).
    pub fn learn<E: VecEnvironment>(
        &mut self,
        env: &mut E,
        total_steps: u64,
        mut on_update: impl FnMut(&Progress, &ActorCritic) -> bool,
    ) -> Progress {
        let n = env.num_envs();
        let f = env.feature_len();
        let t_max = self.config.n_steps;
        let size = n * t_max;
        let mut obs = vec![0.0f32; size * f];
        let mut actions = vec![0u8; size];
        let mut log_probs = vec![0.0f32; size];
        let mut values = vec![0.0f32; size];
        let mut rewards = vec![0.0f32; size];
        let mut dones = vec![false; size];
        // Each transition's discount: γ, or γ^(τ / seconds) in machine time.
        let mut gammas = vec![self.config.gamma; size];
        let mut advantages = vec![0.0f32; size];
        let mut returns = vec![0.0f32; size];
        let mut advice = vec![0u8; size];
        let mut step_actions = vec![Action::Left; n];
        let mut recent: VecDeque<(f32, u32, bool)> = VecDeque::with_capacity(100);
        let mut progress = Progress {
            total_steps,
            ..Progress::default()
        };
        let start = Instant::now();
        let rollouts = total_steps.div_ceil(size as u64).max(1);
        for _ in 0..rollouts {
            if self.config.lr_schedule == LrSchedule::Linear {
                let remaining = 1.0 - progress.steps as f64 / (rollouts * size as u64) as f64;
                self.adam
                    .set_lr(self.config.learning_rate * remaining as f32);
            }
            // 1. Rollout with the current policy.
            for t in 0..t_max {
                let rows = t * n..(t + 1) * n;
                obs[rows.start * f..rows.end * f].copy_from_slice(env.features());
                if let Some(a) = env.advice() {
                    advice[rows.clone()].copy_from_slice(a);
                }
                let x = &obs[rows.start * f..rows.end * f];
                let logits =
                    self.net
                        .actor()
                        .forward(self.net.params(), x, n, &mut self.actor_tape);
                let v = self
                    .net
                    .critic()
                    .forward(self.net.params(), x, n, &mut self.critic_tape);
                values[rows.clone()].copy_from_slice(v);
                let mut lp = [0.0f32; 4];
                for e in 0..n {
                    log_softmax(&logits[e * 4..(e + 1) * 4], &mut lp);
                    let a = sample(&lp, &mut self.rng);
                    actions[rows.start + e] = a as u8;
                    log_probs[rows.start + e] = lp[a];
                    step_actions[e] = Action::ALL[a];
                }
                env.step(&step_actions);
                let (term, trunc) = (env.terminated(), env.truncated());
                if let (DiscountBy::MachineTime { seconds }, Some(tau)) =
                    (self.config.discount_by, env.durations())
                {
                    for e in 0..n {
                        gammas[rows.start + e] = self.config.gamma.powf(tau[e] / seconds);
                    }
                }
                for e in 0..n {
                    let i = rows.start + e;
                    rewards[i] = env.rewards()[e] * self.config.reward_scale;
                    dones[i] = term[e] || trunc[e];
                    if dones[i] {
                        if recent.len() == 100 {
                            recent.pop_front();
                        }
                        recent.push_back(env.finished_episode(e));
                        progress.episodes += 1;
                    }
                    if trunc[e] && !term[e] {
                        // Time limits are not the MDP's: bootstrap from V(s_T).
                        let row = &env.terminal_features()[e * f..(e + 1) * f];
                        let v = self.net.critic().forward(
                            self.net.params(),
                            row,
                            1,
                            &mut self.critic_tape,
                        )[0];
                        rewards[i] += gammas[i] * v;
                    }
                }
            }
            let last_values = self
                .net
                .critic()
                .forward(self.net.params(), env.features(), n, &mut self.critic_tape)
                .to_vec();

            // 2. Advantages.
            let discount = Discount {
                gamma: self.config.gamma,
                lambda: self.config.gae_lambda,
            };
            let timed = self.config.discount_by != DiscountBy::Step;
            gae(
                &rewards,
                &values,
                &dones,
                &last_values,
                discount,
                timed.then_some(gammas.as_slice()),
                (&mut advantages, &mut returns),
            );

            // 3. Update: several epochs of shuffled minibatches.
            progress.loss = self.update(
                &Rollout {
                    obs: &obs,
                    actions: &actions,
                    log_probs: &log_probs,
                    advantages: &advantages,
                    returns: &returns,
                    advice: &advice,
                },
                f,
            );

            // 4. Logging.
            progress.steps += size as u64;
            progress.wall_s = start.elapsed().as_secs_f64();
            progress.spr = progress.steps as f64 / progress.wall_s.max(1e-9);
            if !recent.is_empty() {
                let k = recent.len() as f32;
                progress.mean_return = recent.iter().map(|r| r.0).sum::<f32>() / k;
                progress.mean_length = recent.iter().map(|r| r.1 as f32).sum::<f32>() / k;
                progress.success_rate = recent.iter().filter(|r| r.2).count() as f32 / k;
            }
            if !on_update(&progress, &self.net) {
                break;
            }
        }
        progress
    }

    fn update(&mut self, rollout: &Rollout<'_>, f: usize) -> LossStats {
        let Rollout {
            obs,
            actions,
            log_probs,
            advantages,
            returns,
            advice,
        } = *rollout;
        let size = actions.len();
        let b = self.config.batch_size.min(size);
        let loss_config = LossConfig {
            clip_range: self.config.clip_range,
            ent_coef: self.config.ent_coef,
            vf_coef: self.config.vf_coef,
        };
        let mut order: Vec<usize> = (0..size).collect();
        let mut x = vec![0.0f32; b * f];
        let (mut mb_a, mut mb_lp, mut mb_adv, mut mb_ret, mut mb_advice) = (
            vec![0u8; b],
            vec![0.0f32; b],
            vec![0.0f32; b],
            vec![0.0f32; b],
            vec![0u8; b],
        );
        let mut d_logits = vec![0.0f32; b * 4];
        let mut d_values = vec![0.0f32; b];
        let mut mean = LossStats::default();
        let mut count = 0u32;
        for _ in 0..self.config.n_epochs {
            order.shuffle(&mut self.rng);
            for chunk in order.chunks(b) {
                let m = chunk.len();
                for (j, &i) in chunk.iter().enumerate() {
                    x[j * f..(j + 1) * f].copy_from_slice(&obs[i * f..(i + 1) * f]);
                    mb_a[j] = actions[i];
                    mb_lp[j] = log_probs[i];
                    mb_adv[j] = advantages[i];
                    mb_ret[j] = returns[i];
                    mb_advice[j] = advice[i];
                }
                if self.config.normalize_advantage {
                    normalize(&mut mb_adv[..m]);
                }
                let params = self.net.params();
                let logits = self
                    .net
                    .actor()
                    .forward(params, &x[..m * f], m, &mut self.actor_tape);
                let values =
                    self.net
                        .critic()
                        .forward(params, &x[..m * f], m, &mut self.critic_tape);
                let mut stats = ppo_loss(
                    &Minibatch {
                        logits,
                        values,
                        actions: &mb_a[..m],
                        old_log_probs: &mb_lp[..m],
                        advantages: &mb_adv[..m],
                        returns: &mb_ret[..m],
                    },
                    &loss_config,
                    &mut d_logits[..m * 4],
                    &mut d_values[..m],
                );
                if self.config.guide_coef > 0.0 {
                    stats.guide = guide_loss(
                        logits,
                        &mb_advice[..m],
                        self.config.guide_coef,
                        &mut d_logits[..m * 4],
                    );
                    stats.loss += self.config.guide_coef * stats.guide;
                }
                self.grads.fill(0.0);
                let params = self.net.params();
                self.net.actor().backward(
                    params,
                    &mut self.grads,
                    &mut self.actor_tape,
                    &d_logits[..m * 4],
                );
                self.net.critic().backward(
                    params,
                    &mut self.grads,
                    &mut self.critic_tape,
                    &d_values[..m],
                );
                clip_grad_norm(&mut self.grads, self.config.max_grad_norm);
                self.adam.step(self.net.params_mut(), &self.grads);
                mean.policy_loss += stats.policy_loss;
                mean.value_loss += stats.value_loss;
                mean.entropy += stats.entropy;
                mean.loss += stats.loss;
                mean.clip_fraction += stats.clip_fraction;
                mean.approx_kl += stats.approx_kl;
                mean.guide += stats.guide;
                count += 1;
            }
        }
        let k = count.max(1) as f32;
        LossStats {
            policy_loss: mean.policy_loss / k,
            value_loss: mean.value_loss / k,
            entropy: mean.entropy / k,
            loss: mean.loss / k,
            clip_fraction: mean.clip_fraction / k,
            approx_kl: mean.approx_kl / k,
            guide: mean.guide / k,
        }
    }
}

/// One rollout's buffers, `n_envs × n_steps` rows each.
#[derive(Clone, Copy)]
struct Rollout<'a> {
    obs: &'a [f32],
    actions: &'a [u8],
    log_probs: &'a [f32],
    advantages: &'a [f32],
    returns: &'a [f32],
    /// Advised actions per row (bitmasks, 0: none).
    advice: &'a [u8],
}

/// Samples an index from log-probabilities.
fn sample<R: Rng + ?Sized>(log_probs: &[f32], rng: &mut R) -> usize {
    let u: f32 = rng.random();
    let mut acc = 0.0;
    for (i, lp) in log_probs.iter().enumerate() {
        acc += lp.exp();
        if u < acc {
            return i;
        }
    }
    log_probs.len() - 1
}
