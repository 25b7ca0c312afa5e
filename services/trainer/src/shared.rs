//! Stage III (shared training) and Stage IV (shared testing): PPO on the
//! `assist` MDP with a simulated human and `z1` from the cVAE encoder.
//!
//! Each step the human proposes `a_H` for the current state; the encoder turns
//! the last two steps of `(error, a_H, state)` into `z1`; the shared policy
//! reads `features ++ z1 ++ onehot(a_H + 1)` and its action is executed
//! (unless the trial's override fires). The error is measured against the
//! Stage I policy, the surrogate optimum.
//!
//! `π_sh` starts from the Stage I policy: its first layers get zero weights
//! for the ten new inputs, and the critic's output is rescaled to the shared
//! reward (about `c1` times the grid reward, under each stage's reward
//! scale). DESIGN leaves the initialisation open; this one makes 5·10⁵ steps
//! at lr 1e-4 enough.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tandem_env::human::{Human, Preset, Replay};
use tandem_env::{
    Action, AssistConfig, EpisodeMetrics, GridConfig, GridWorld, HumanAction, Layout, Z1_LEN,
    assist_step, write_assist_features, write_features,
};
use tandem_models::fused::Tape;
use tandem_models::{ActorCritic, ActorCriticSpec, Cvae, WindowStep, error_class};

use crate::ppo::{LrSchedule, Ppo, PpoConfig, Progress, VecEnvironment};

/// How `z1` reaches the policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Z1Mode {
    /// The encoder's `z1`.
    On,
    /// Encoded but zeroed before the policy sees it (the paper's ablation).
    Zeroed,
}

/// Stage III settings: the paper's batch 64, lr 1e-4, N = 5·10⁵.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SharedConfig {
    /// The grid world.
    pub grid: GridConfig,
    /// `c1`, `c2` and the override.
    pub assist: AssistConfig,
    /// The simulated human trained with, unless a replay table is given.
    pub human: Preset,
    /// The recorded trials a replay human was built from (DESIGN §4: the
    /// action most often taken in each state, none in unseen states), if
    /// training used one instead of the preset.
    pub replay: Option<String>,
    /// z1 on or zeroed.
    pub z1: Z1Mode,
    /// PPO hyper-parameters.
    pub ppo: PpoConfig,
    /// Environment steps.
    pub steps: u64,
    /// Seed.
    pub seed: u64,
}

impl Default for SharedConfig {
    fn default() -> Self {
        Self {
            grid: GridConfig::default(),
            assist: AssistConfig::default(),
            human: Preset::Expert,
            replay: None,
            z1: Z1Mode::On,
            ppo: PpoConfig {
                n_envs: 8,
                n_steps: 256,
                batch_size: 64,
                learning_rate: 1e-4,
                lr_schedule: LrSchedule::Linear,
                reward_scale: 0.001,
                ..PpoConfig::default()
            },
            steps: 500_000,
            seed: 0,
        }
    }
}

/// The greedy action of a network on one feature row.
fn greedy(net: &ActorCritic, tape: &mut Tape, features: &[f32]) -> Action {
    Action::ALL[net.greedy(features, tape)]
}

/// What every shared-autonomy environment needs besides its human.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The grid world.
    pub grid: GridConfig,
    /// `c1`, `c2`, override.
    pub assist: AssistConfig,
    /// The Stage I policy: the surrogate optimum for the human's error.
    pub surrogate: ActorCritic,
    /// The Stage II encoder; without one `z1` is zero.
    pub cvae: Option<Cvae>,
    /// z1 on or zeroed.
    pub z1: Z1Mode,
}

/// N shared-autonomy episodes with simulated humans, auto-reset.
pub struct AssistVecEnv {
    grid: GridConfig,
    assist: AssistConfig,
    worlds: Vec<GridWorld>,
    humans: Vec<Box<dyn Human>>,
    rngs: Vec<ChaCha8Rng>,
    pending: Vec<HumanAction>,
    previous: Vec<Option<WindowStep>>,
    z1: Vec<[f32; Z1_LEN]>,
    cvae: Option<Cvae>,
    z1_mode: Z1Mode,
    surrogate: ActorCritic,
    tape: Tape,
    grid_features: Vec<f32>,
    feature_len: usize,
    features: Vec<f32>,
    terminal_features: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    running: Vec<EpisodeMetrics>,
    finished: Vec<EpisodeMetrics>,
}

impl AssistVecEnv {
    /// `n` environments, each with its own human from `make_human`.
    pub fn new(
        setup: Setup,
        n: usize,
        seed: u64,
        mut make_human: impl FnMut() -> Box<dyn Human>,
    ) -> Self {
        let Setup {
            grid,
            assist,
            surrogate,
            cvae,
            z1: z1_mode,
        } = setup;
        let feature_len = grid.feature_len() + Z1_LEN + 5;
        let mut env = Self {
            grid,
            assist,
            worlds: Vec::with_capacity(n),
            humans: (0..n).map(|_| make_human()).collect(),
            rngs: (0..n)
                .map(|i| {
                    let mut rng = ChaCha8Rng::seed_from_u64(seed);
                    rng.set_stream(i as u64);
                    rng
                })
                .collect(),
            pending: vec![None; n],
            previous: vec![None; n],
            z1: vec![[0.0; Z1_LEN]; n],
            cvae,
            z1_mode,
            surrogate,
            tape: Tape::default(),
            grid_features: vec![0.0; grid.feature_len()],
            feature_len,
            features: vec![0.0; n * feature_len],
            terminal_features: vec![0.0; n * feature_len],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            running: vec![EpisodeMetrics::default(); n],
            finished: vec![EpisodeMetrics::default(); n],
        };
        for i in 0..n {
            let layout = Layout::sample(&grid, &mut env.rngs[i]);
            env.worlds.push(GridWorld::new(grid, &layout));
            env.observe(i);
        }
        env
    }

    /// Asks env `i`'s human for its proposal, updates `z1`, writes features.
    fn observe(&mut self, i: usize) {
        let world = &self.worlds[i];
        let human = self.humans[i].act(world, &mut self.rngs[i]);
        self.pending[i] = human;
        write_features(world, &mut self.grid_features);
        let optimum = greedy(&self.surrogate, &mut self.tape, &self.grid_features);
        let step = WindowStep {
            error: error_class(human, optimum),
            human,
            features: self.grid_features.clone(),
        };
        if let Some(cvae) = &mut self.cvae {
            let first = self.previous[i].take().unwrap_or_else(|| WindowStep {
                error: 3,
                human: None,
                features: step.features.clone(),
            });
            let z = cvae.encode(&[first, step.clone()]);
            self.z1[i] = match self.z1_mode {
                Z1Mode::On => z,
                Z1Mode::Zeroed => [0.0; Z1_LEN],
            };
        }
        self.previous[i] = Some(step);
        let f = self.feature_len;
        write_assist_features(
            world,
            &self.z1[i],
            human,
            &mut self.features[i * f..(i + 1) * f],
        );
    }

    /// The human's pending proposal in env `i`.
    pub fn pending(&self, i: usize) -> HumanAction {
        self.pending[i]
    }

    /// Metrics of the episode that ended most recently in env `i`.
    pub fn finished_metrics(&self, i: usize) -> &EpisodeMetrics {
        &self.finished[i]
    }
}

impl VecEnvironment for AssistVecEnv {
    fn num_envs(&self) -> usize {
        self.worlds.len()
    }
    fn feature_len(&self) -> usize {
        self.feature_len
    }
    fn features(&self) -> &[f32] {
        &self.features
    }
    fn step(&mut self, actions: &[Action]) {
        let f = self.feature_len;
        for (i, &agent) in actions.iter().enumerate() {
            let step = assist_step(
                &mut self.worlds[i],
                &self.assist,
                self.pending[i],
                agent,
                &mut self.rngs[i],
            )
            .unwrap_or_else(|_| unreachable!("finished episodes are reset at once"));
            self.running[i].record(&step);
            self.rewards[i] = step.reward as f32;
            self.terminated[i] = step.grid.terminated;
            self.truncated[i] = step.grid.truncated;
            if step.grid.done() {
                let (world, z1) = (&self.worlds[i], &self.z1[i]);
                write_assist_features(
                    world,
                    z1,
                    None,
                    &mut self.terminal_features[i * f..(i + 1) * f],
                );
                self.finished[i] = std::mem::take(&mut self.running[i]);
                let layout = Layout::sample(&self.grid, &mut self.rngs[i]);
                self.worlds[i] = GridWorld::new(self.grid, &layout);
                self.previous[i] = None;
                self.z1[i] = [0.0; Z1_LEN];
            }
            self.observe(i);
        }
    }
    fn rewards(&self) -> &[f32] {
        &self.rewards
    }
    fn terminated(&self) -> &[bool] {
        &self.terminated
    }
    fn truncated(&self) -> &[bool] {
        &self.truncated
    }
    fn terminal_features(&self) -> &[f32] {
        &self.terminal_features
    }
    fn finished_episode(&self, i: usize) -> (f32, u32, bool) {
        let m = &self.finished[i];
        (m.return_ as f32, m.steps, m.success)
    }
}

/// `π_sh` initialised from the Stage I policy (see the module docs); the
/// value layer is multiplied by `value_scale`.
pub fn warm_start(pretrained: &ActorCritic, inputs: usize, value_scale: f32) -> ActorCritic {
    let old = pretrained.spec();
    let mut net = ActorCritic::zeros(ActorCriticSpec {
        inputs,
        hidden: old.hidden.clone(),
        actions: old.actions,
    });
    let value_layer = format!("critic.{}.", old.hidden.len());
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
}

/// Runs Stage III with the preset human, or with `replay` when given.
/// `pretrain_reward_scale` is the reward scale the Stage I critic learned
/// under.
pub fn train_shared(
    config: &SharedConfig,
    pretrained: &ActorCritic,
    pretrain_reward_scale: f32,
    cvae: Option<Cvae>,
    replay: Option<&Replay>,
    mut on_update: impl FnMut(&Progress) -> bool,
) -> SharedTrained {
    let preset = config.human;
    let setup = Setup {
        grid: config.grid,
        assist: config.assist,
        surrogate: pretrained.clone(),
        cvae,
        z1: config.z1,
    };
    let make_human = || -> Box<dyn Human> {
        match replay {
            Some(table) => Box::new(table.clone()),
            None => preset.build(),
        }
    };
    let mut env = AssistVecEnv::new(setup, config.ppo.n_envs, config.seed, make_human);
    let inputs = env.feature_len();
    let value_scale = config.assist.c1 as f32 * config.ppo.reward_scale / pretrain_reward_scale;
    let net = warm_start(pretrained, inputs, value_scale);
    let mut ppo = Ppo::with_net(
        config.ppo.clone(),
        net,
        ChaCha8Rng::seed_from_u64(config.seed),
    );
    let mut curve = Vec::new();
    let progress = ppo.learn(&mut env, config.steps, |p, _| {
        curve.push(p.clone());
        on_update(p)
    });
    SharedTrained {
        net: ppo.net().clone(),
        progress,
        curve,
    }
}

/// One row of the Stage IV table: a human and the means over its tests.
#[derive(Debug, Clone, Serialize)]
pub struct StageFourRow {
    /// The human preset.
    pub human: Preset,
    /// Episodes played.
    pub tests: usize,
    /// Per-episode metrics.
    pub episodes: Vec<EpisodeMetrics>,
    /// Fraction that reached the goal.
    pub success_rate: f64,
    /// Mean steps.
    pub mean_steps: f64,
    /// Mean human interactions.
    pub mean_ha_interactions: f64,
    /// Mean agent-followed-human steps.
    pub mean_aa_followed: f64,
    /// Σ aa_followed / Σ ha_interactions.
    pub follow_rate: f64,
    /// Mean shared return.
    pub mean_return: f64,
}

/// Stage IV: `π_sh` (greedy) against each human for `tests` episodes.
pub fn stage_four(
    setup: &Setup,
    policy: &ActorCritic,
    humans: &[Preset],
    tests: usize,
    seed: u64,
) -> Vec<StageFourRow> {
    humans
        .iter()
        .map(|&preset| {
            let mut env = AssistVecEnv::new(setup.clone(), 1, seed, || preset.build());
            let mut tape = Tape::default();
            let mut episodes = Vec::with_capacity(tests);
            while episodes.len() < tests {
                let action = greedy(policy, &mut tape, env.features());
                env.step(&[action]);
                if env.terminated()[0] || env.truncated()[0] {
                    episodes.push(*env.finished_metrics(0));
                }
            }
            let n = tests.max(1) as f64;
            let sum = |f: fn(&EpisodeMetrics) -> f64| episodes.iter().map(f).sum::<f64>();
            let ha = sum(|m| f64::from(m.ha_interactions));
            let followed = sum(|m| f64::from(m.aa_followed));
            StageFourRow {
                human: preset,
                tests,
                success_rate: sum(|m| f64::from(u8::from(m.success))) / n,
                mean_steps: sum(|m| f64::from(m.steps)) / n,
                mean_ha_interactions: ha / n,
                mean_aa_followed: followed / n,
                follow_rate: if ha > 0.0 { followed / ha } else { 0.0 },
                mean_return: sum(|m| m.return_) / n,
                episodes,
            }
        })
        .collect()
}

/// Manifest metrics of a Stage IV table.
pub fn table_metrics(rows: &[StageFourRow]) -> BTreeMap<String, f64> {
    let mut m = BTreeMap::new();
    for row in rows {
        m.insert(
            format!("{}_success_rate", row.human.name()),
            row.success_rate,
        );
        m.insert(format!("{}_follow_rate", row.human.name()), row.follow_rate);
        m.insert(format!("{}_mean_return", row.human.name()), row.mean_return);
    }
    m
}

/// The input length of `π_sh` on a grid.
pub fn shared_inputs(grid: &GridConfig) -> usize {
    grid.feature_len() + Z1_LEN + tandem_env::HUMAN_ONEHOT_LEN
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warm_start_keeps_the_stage_one_policy_and_rescales_the_value() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let old = ActorCritic::new(ActorCriticSpec::paper(40), &mut rng);
        let new = warm_start(&old, 50, 3.0);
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
