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
mod progress;
mod rollout;

use std::time::Instant;

use rand::seq::SliceRandom;
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tandem_env::Action;
use tandem_models::fused::{Adam, AdamConfig, Tape};
use tandem_models::{ActorCritic, ActorCriticSpec};

pub use config::{DiscountBy, LrSchedule, PpoConfig};
pub use env::VecEnvironment;
pub use gae::{Discount, gae};
pub use loss::{
    LossConfig, LossStats, Minibatch, clip_grad_norm, guide_loss, log_softmax, normalize, ppo_loss,
};
pub use progress::Progress;
use rollout::{Batch, Buffers, Recent, Rollout};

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
        let (n, f) = (env.num_envs(), env.feature_len());
        let t_max = self.config.n_steps;
        let size = n * t_max;
        let mut buffers = Buffers::new(n * t_max, n, f, self.config.gamma);
        let mut recent = Recent::default();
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
                self.act(env, &mut buffers, t * n);
                progress.episodes += self.record(env, &mut buffers, t * n, &mut recent);
            }
            let last_values = self
                .net
                .critic()
                .forward(self.net.params(), env.features(), n, &mut self.critic_tape)
                .to_vec();

            // 2. Advantages.
            self.advantages(&mut buffers, &last_values);

            // 3. Update: several epochs of shuffled minibatches.
            progress.loss = self.update(&buffers.rollout(), f);

            // 4. Logging.
            progress.steps += size as u64;
            progress.wall_s = start.elapsed().as_secs_f64();
            progress.spr = progress.steps as f64 / progress.wall_s.max(1e-9);
            recent.report(&mut progress);
            if !on_update(&progress, &self.net) {
                break;
            }
        }
        progress
    }

    /// One step of every environment from row `first` of the buffers on:
    /// the observations (and advice) stored, the values, an action sampled
    /// for each, and the environments stepped.
    fn act<E: VecEnvironment>(&mut self, env: &mut E, buffers: &mut Buffers, first: usize) {
        let (n, f) = (env.num_envs(), env.feature_len());
        let rows = first..first + n;
        buffers.obs[rows.start * f..rows.end * f].copy_from_slice(env.features());
        if let Some(a) = env.advice() {
            buffers.advice[rows.clone()].copy_from_slice(a);
        }
        let x = &buffers.obs[rows.start * f..rows.end * f];
        let logits = self
            .net
            .actor()
            .forward(self.net.params(), x, n, &mut self.actor_tape);
        let v = self
            .net
            .critic()
            .forward(self.net.params(), x, n, &mut self.critic_tape);
        buffers.values[rows.clone()].copy_from_slice(v);
        let mut lp = [0.0f32; 4];
        for e in 0..n {
            log_softmax(&logits[e * 4..(e + 1) * 4], &mut lp);
            let a = sample(&lp, &mut self.rng);
            buffers.actions[rows.start + e] = a as u8;
            buffers.log_probs[rows.start + e] = lp[a];
            buffers.step_actions[e] = Action::ALL[a];
        }
        env.step(&buffers.step_actions);
    }

    /// What the step just taken gave, from row `first` on: the rewards
    /// (a truncated episode's bootstrapped from the value of its last
    /// observation), the ends, the discounts; finished episodes go into
    /// `recent`. Returns how many episodes finished.
    fn record<E: VecEnvironment>(
        &mut self,
        env: &E,
        buffers: &mut Buffers,
        first: usize,
        recent: &mut Recent,
    ) -> u64 {
        let (n, f) = (env.num_envs(), env.feature_len());
        let (term, trunc) = (env.terminated(), env.truncated());
        // Each transition's discount: γ, or γ^(τ / seconds) in machine time.
        if let (DiscountBy::MachineTime { seconds }, Some(tau)) =
            (self.config.discount_by, env.durations())
        {
            for (gamma, tau) in buffers.gammas[first..first + n].iter_mut().zip(tau) {
                *gamma = self.config.gamma.powf(tau / seconds);
            }
        }
        let mut finished = 0;
        for e in 0..n {
            let i = first + e;
            buffers.rewards[i] = env.rewards()[e] * self.config.reward_scale;
            buffers.dones[i] = term[e] || trunc[e];
            if buffers.dones[i] {
                recent.push(env.finished_episode(e));
                finished += 1;
            }
            if trunc[e] && !term[e] {
                // Time limits are not the MDP's: bootstrap from V(s_T).
                let row = &env.terminal_features()[e * f..(e + 1) * f];
                let v = self
                    .net
                    .critic()
                    .forward(self.net.params(), row, 1, &mut self.critic_tape)[0];
                buffers.rewards[i] += buffers.gammas[i] * v;
            }
        }
        finished
    }

    /// GAE(λ) advantages and returns of the rollout in `buffers`.
    fn advantages(&self, buffers: &mut Buffers, last_values: &[f32]) {
        let discount = Discount {
            gamma: self.config.gamma,
            lambda: self.config.gae_lambda,
        };
        let timed = self.config.discount_by != DiscountBy::Step;
        gae(
            &buffers.rewards,
            &buffers.values,
            &buffers.dones,
            last_values,
            discount,
            timed.then_some(buffers.gammas.as_slice()),
            (&mut buffers.advantages, &mut buffers.returns),
        );
    }

    /// Several epochs of shuffled minibatches over `rollout`; the loss
    /// terms' means.
    fn update(&mut self, rollout: &Rollout<'_>, f: usize) -> LossStats {
        let size = rollout.actions.len();
        let b = self.config.batch_size.min(size);
        let mut order: Vec<usize> = (0..size).collect();
        let mut batch = Batch::new(b, f);
        let mut sum = LossStats::default();
        let mut count = 0u32;
        for _ in 0..self.config.n_epochs {
            order.shuffle(&mut self.rng);
            for chunk in order.chunks(b) {
                batch.gather(rollout, chunk, f);
                if self.config.normalize_advantage {
                    normalize(&mut batch.advantages[..chunk.len()]);
                }
                sum.add(&self.step(&mut batch, chunk.len(), f));
                count += 1;
            }
        }
        sum.mean(count)
    }

    /// One gradient step on the first `m` rows of `batch`: the loss, its
    /// gradients through both networks, clipped, and Adam.
    fn step(&mut self, batch: &mut Batch, m: usize, f: usize) -> LossStats {
        let loss_config = LossConfig {
            clip_range: self.config.clip_range,
            ent_coef: self.config.ent_coef,
            vf_coef: self.config.vf_coef,
        };
        let params = self.net.params();
        let x = &batch.x[..m * f];
        let logits = self.net.actor().forward(params, x, m, &mut self.actor_tape);
        let values = self
            .net
            .critic()
            .forward(params, x, m, &mut self.critic_tape);
        let mut stats = ppo_loss(
            &Minibatch {
                logits,
                values,
                actions: &batch.actions[..m],
                old_log_probs: &batch.log_probs[..m],
                advantages: &batch.advantages[..m],
                returns: &batch.returns[..m],
            },
            &loss_config,
            &mut batch.d_logits[..m * 4],
            &mut batch.d_values[..m],
        );
        if self.config.guide_coef > 0.0 {
            stats.guide = guide_loss(
                logits,
                &batch.advice[..m],
                self.config.guide_coef,
                &mut batch.d_logits[..m * 4],
            );
            stats.loss += self.config.guide_coef * stats.guide;
        }
        self.grads.fill(0.0);
        let params = self.net.params();
        self.net.actor().backward(
            params,
            &mut self.grads,
            &mut self.actor_tape,
            &batch.d_logits[..m * 4],
        );
        self.net.critic().backward(
            params,
            &mut self.grads,
            &mut self.critic_tape,
            &batch.d_values[..m],
        );
        clip_grad_norm(&mut self.grads, self.config.max_grad_norm);
        self.adam.step(self.net.params_mut(), &self.grads);
        stats
    }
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
