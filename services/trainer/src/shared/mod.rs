//! Stage III (shared training): PPO on the `assist` MDP with simulated humans
//! and `z1` from the cVAE encoder. Stage IV and the shaping metrics are in
//! [`crate::shaping`].
//!
//! `π_sh` starts from the Stage I policy (warm start: its first layers get
//! zero weights for the ten new inputs, and the critic's output is rescaled to
//! the shared reward), or from scratch. DESIGN leaves the initialisation open;
//! both are offered and the report compares them.

pub mod checkpoints;
mod env;
pub mod guide;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tandem_env::human::{Preset, Replay};
use tandem_env::{AssistConfig, GridConfig};
use tandem_models::{ActorCritic, ActorCriticSpec, Cvae};

use crate::humans::{HumanPool, HumanSource, PoolError};
use crate::ppo::{DiscountBy, LrSchedule, Ppo, PpoConfig, Progress, VecEnvironment};

pub use checkpoints::{Checkpoint, Checkpoints};
pub use env::AssistVecEnv;
pub use tandem_models::seat::{Observer, Seat, Setup, Z1Mode};

/// Where `π_sh`'s weights start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Init {
    /// From the Stage I policy, zero weights on `z1` and `a_H`.
    Warm,
    /// Fresh orthogonal weights.
    Scratch,
}

/// Stage III settings: the paper's batch 64, lr 1e-4, N = 5·10⁵, c = [10, 10]
/// at the literal R1 scale. What DESIGN leaves open is set from the
/// measurements in docs/learning.md ("Policy shaping"): the four presets drawn per
/// episode (with the expert alone, following is always right and the policy
/// learns to follow noisy humans too), a warm start softened by a
/// temperature of 3, and GAE λ = 0.5 (the R2 signal is a tenth of the return
/// noise at λ = 0.95).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SharedConfig {
    /// The grid world.
    pub grid: GridConfig,
    /// `c1`, `c2`, the override and the scale of `R1`.
    pub assist: AssistConfig,
    /// The training humans, one drawn uniformly for every episode.
    pub humans: Vec<HumanSource>,
    /// Where the replay table of the replay sources came from (a file or
    /// trial ids), if any of them is used.
    pub replay: Option<String>,
    /// z1 on or zeroed.
    pub z1: Z1Mode,
    /// Warm start or from scratch.
    pub init: Init,
    /// The warm start's logits are divided by this (1: the Stage I policy
    /// as it is).
    pub init_temperature: f32,
    /// PPO learns from the reward plus the potential-based shaping term
    /// `c1·(γΦ(s') − Φ(s))` of the exact planner's potential. It leaves every
    /// optimal policy of the MDP as it is (Ng et al. 1999) and takes the
    /// cut, store and goal spikes out of the returns, so the small `c2·R2`
    /// is no longer lost in their noise.
    pub potential_shaping: bool,
    /// PPO hyper-parameters. `reward_scale` is per unit of literal `R1`:
    /// under the normalised scale the learner multiplies it by 20, so the
    /// critic sees returns of the same size either way.
    pub ppo: PpoConfig,
    /// Environment steps.
    pub steps: u64,
    /// Seed.
    pub seed: u64,
    /// Greedy play of the policy on held-out layouts while it trains
    /// ([`checkpoints`]); none by default.
    pub checkpoints: Option<Checkpoints>,
}

impl Default for SharedConfig {
    fn default() -> Self {
        Self {
            grid: GridConfig::default(),
            assist: AssistConfig::default(),
            humans: Preset::ALL.into_iter().map(HumanSource::Preset).collect(),
            replay: None,
            z1: Z1Mode::On,
            init: Init::Warm,
            init_temperature: 3.0,
            potential_shaping: false,
            ppo: PpoConfig {
                n_envs: 8,
                n_steps: 256,
                batch_size: 64,
                learning_rate: 1e-4,
                lr_schedule: LrSchedule::Linear,
                reward_scale: 0.001,
                gae_lambda: 0.5,
                ..PpoConfig::default()
            },
            steps: 500_000,
            seed: 0,
            checkpoints: None,
        }
    }
}

/// Why a Stage III configuration cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SharedConfigError {
    /// The assist settings are out of range.
    #[error("assist: {0}")]
    Assist(tandem_env::ConfigError),
    /// No training human.
    #[error("shared training needs at least one human")]
    NoHumans,
    /// Discounting by machine time (a Stage I setting).
    #[error(
        "ppo.discount_by: machine time is a Stage I (pretrain) setting; Stage III discounts per step"
    )]
    MachineTime,
}

impl SharedConfig {
    /// The same run with planner guidance ([`guide`]): the guidance term at
    /// [`guide::GUIDE_COEF`] and Adam at [`guide::GUIDED_LEARNING_RATE`]
    /// (the guidance is supervised, and learns at a supervised rate). The
    /// shipped `π_sh`'s recipe; without it Stage III is the paper's PPO.
    pub fn guided(mut self) -> Self {
        self.ppo.guide_coef = guide::GUIDE_COEF;
        self.ppo.learning_rate = guide::GUIDED_LEARNING_RATE;
        self
    }

    /// Trains with the replay of recorded trials from `source` (a file or
    /// trial ids): the replay becomes the only training human unless the
    /// humans already name a replay source.
    pub fn use_replay(&mut self, source: String) {
        self.replay = Some(source);
        if !self.humans.iter().any(|h| h.needs_replay()) {
            self.humans = vec![HumanSource::Replay];
        }
    }

    /// Checks what Stage III needs beyond each part's own rules: a valid
    /// assist, at least one human, and a per-step discount.
    ///
    /// # Errors
    /// [`SharedConfigError`] naming what is wrong.
    pub fn check(&self) -> Result<(), SharedConfigError> {
        self.assist.validate().map_err(SharedConfigError::Assist)?;
        if self.humans.is_empty() {
            return Err(SharedConfigError::NoHumans);
        }
        if self.ppo.discount_by != DiscountBy::Step {
            return Err(SharedConfigError::MachineTime);
        }
        Ok(())
    }

    /// The PPO configuration the learner runs with (reward scale per unit of
    /// the configured `R1`).
    pub fn learner(&self) -> PpoConfig {
        PpoConfig {
            reward_scale: self.ppo.reward_scale / self.assist.r1_scale.factor() as f32,
            ..self.ppo.clone()
        }
    }
}

/// `π_sh` initialised from the Stage I policy (see the module docs); the
/// value layer is multiplied by `value_scale`, the logits divided by
/// `temperature`.
///
/// Why a temperature: the Stage I policy is nearly deterministic, also
/// between actions that are equally good, so a warm start almost never
/// tries the human's equally good alternative and never learns that
/// following it pays `c2`. A softened start keeps the greedy choice (the
/// order of the logits) and gives the alternatives a real chance.
pub fn warm_start(
    pretrained: &ActorCritic,
    inputs: usize,
    value_scale: f32,
    temperature: f32,
) -> ActorCritic {
    let old = pretrained.spec();
    let mut net = ActorCritic::zeros(ActorCriticSpec {
        inputs,
        hidden: old.hidden.clone(),
        actions: old.actions,
    });
    let value_layer = format!("critic.{}.", old.hidden.len());
    let logit_layer = format!("actor.{}.", old.hidden.len());
    for ((name, from, shape), (_, to, new_shape)) in pretrained.slots().into_iter().zip(net.slots())
    {
        let data = &pretrained.params()[from];
        let dst = &mut net.params_mut()[to];
        if shape != new_shape {
            // First layer: copy the grid columns, zero the new ones.
            let (old_cols, new_cols) = (shape[1], new_shape[1]);
            for (src, dst) in data
                .chunks_exact(old_cols)
                .zip(dst.chunks_exact_mut(new_cols))
            {
                dst[..old_cols].copy_from_slice(src);
            }
        } else {
            let scale = if name.starts_with(&value_layer) {
                value_scale
            } else if name.starts_with(&logit_layer) {
                1.0 / temperature
            } else {
                1.0
            };
            for (d, &s) in dst.iter_mut().zip(data) {
                *d = s * scale;
            }
        }
    }
    net
}

/// The outcome of Stage III.
pub struct SharedTrained {
    /// `π_sh`.
    pub net: ActorCritic,
    /// Progress after the last update.
    pub progress: Progress,
    /// Progress after every update.
    pub curve: Vec<Progress>,
    /// The checkpoints, if the run had them.
    pub checkpoints: Vec<Checkpoint>,
}

/// Runs Stage III with the configured humans; `replay` is the table the
/// replay sources play from. `pretrain_reward_scale` is the reward scale the
/// Stage I critic learned under. `on_update` sees the progress after every
/// update, with the update's checkpoint if one was due, and returns `false`
/// to stop.
///
/// # Errors
/// [`PoolError`] when the humans cannot be built.
pub fn train_shared(
    config: &SharedConfig,
    pretrained: &ActorCritic,
    pretrain_reward_scale: f32,
    cvae: Option<Cvae>,
    replay: Option<&Replay>,
    mut on_update: impl FnMut(&Progress, Option<&Checkpoint>) -> bool,
) -> Result<SharedTrained, PoolError> {
    let pool = HumanPool::new(config.humans.clone(), replay.cloned())?;
    let setup = Setup {
        grid: config.grid,
        assist: config.assist,
        surrogate: pretrained.clone(),
        cvae,
        z1: config.z1,
    };
    let learner = config.learner();
    let shaping = config.potential_shaping.then_some(learner.gamma);
    let guided = learner.guide_coef > 0.0;
    let mut env = AssistVecEnv::new(&setup, learner.n_envs, config.seed, pool, shaping, guided);
    let inputs = env.feature_len();
    let mut ppo = match config.init {
        Init::Warm => {
            // The Stage I critic predicts unshaped returns; under shaping
            // the values are other ones, and its output layer starts at zero.
            let value_scale = if config.potential_shaping {
                0.0
            } else {
                config.assist.c1 as f32
                    * config.assist.r1_scale.factor() as f32
                    * learner.reward_scale
                    / pretrain_reward_scale
            };
            let net = warm_start(pretrained, inputs, value_scale, config.init_temperature);
            Ppo::with_net(learner, net, ChaCha8Rng::seed_from_u64(config.seed))
        }
        Init::Scratch => Ppo::new(learner, inputs, config.seed),
    };
    let mut judge = config
        .checkpoints
        .as_ref()
        .map(|c| checkpoints::Judge::new(c, &setup, &config.humans));
    let mut checkpoints = Vec::new();
    let mut curve = Vec::new();
    let progress = ppo.learn(&mut env, config.steps, |p, net| {
        curve.push(p.clone());
        let due = judge.as_mut().and_then(|j| {
            // The last update always closes the curve.
            if p.steps >= p.total_steps {
                Some(j.play(p.steps, net))
            } else {
                j.due(p.steps, net)
            }
        });
        checkpoints.extend(due);
        on_update(p, due.as_ref())
    });
    Ok(SharedTrained {
        net: ppo.net().clone(),
        progress,
        curve,
        checkpoints,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_models::fused::Tape;

    #[test]
    fn warm_start_keeps_the_stage_one_policy_and_rescales_the_value() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let old = ActorCritic::new(ActorCriticSpec::paper(40), &mut rng);
        let new = warm_start(&old, 50, 3.0, 1.0);
        let mut tape = Tape::default();
        for i in 0..20 {
            let grid: Vec<f32> = (0..40).map(|k| ((i * 7 + k) % 5) as f32 - 2.0).collect();
            let mut shared = grid.clone();
            shared.extend((0..10).map(|k| k as f32 * 0.3 - i as f32 * 0.1));
            // Whatever z1 and a_H say, the warm-started actor acts as Stage I.
            let a = old
                .actor()
                .forward(old.params(), &grid, 1, &mut tape)
                .to_vec();
            let b = new
                .actor()
                .forward(new.params(), &shared, 1, &mut tape)
                .to_vec();
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() < 1e-5);
            }
            let v_old = old.critic().forward(old.params(), &grid, 1, &mut tape)[0];
            let v_new = new.critic().forward(new.params(), &shared, 1, &mut tape)[0];
            assert!((3.0 * v_old - v_new).abs() < 1e-4, "{v_old} {v_new}");
        }
    }
}
