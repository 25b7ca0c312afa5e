//! Shared-autonomy episodes with simulated humans: one [`Seat`] per episode,
//! the [`Setup`] that turns a seat into the shared policy's input, and
//! [`AssistVecEnv`], N seats auto-reset for PPO.
//!
//! Each step the human proposes `a_H` for the current state; the encoder turns
//! the last two steps of `(error, a_H, state)` into `z1`; the shared policy
//! reads `features ++ z1 ++ onehot(a_H + 1)`. The error is measured against
//! the Stage I policy, the surrogate optimum.

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tandem_env::human::Human;
use tandem_env::{
    Action, AssistConfig, AssistStep, DEFAULT_STATE_LIMIT, EpisodeMetrics, GridConfig, GridWorld,
    HumanAction, Layout, Solution, Z1_LEN, assist_step, potential, write_assist_features,
    write_features,
};
use tandem_models::fused::Tape;
use tandem_models::{ActorCritic, Cvae, WindowStep, error_class};

use super::guide::advice;
use crate::humans::HumanPool;
use crate::ppo::VecEnvironment;

/// How `z1` reaches the policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Z1Mode {
    /// The encoder's `z1`.
    On,
    /// Encoded but zeroed before the policy sees it (the paper's ablation).
    Zeroed,
}

/// The greedy action of a network on one feature row.
pub(crate) fn greedy(net: &ActorCritic, tape: &mut Tape, features: &[f32]) -> Action {
    Action::ALL[net.greedy(features, tape)]
}

/// What every shared-autonomy environment needs besides its human.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The grid world.
    pub grid: GridConfig,
    /// `c1`, `c2`, override, the scale of `R1`.
    pub assist: AssistConfig,
    /// The Stage I policy: the surrogate optimum for the human's error.
    pub surrogate: ActorCritic,
    /// The Stage II encoder; without one `z1` is zero.
    pub cvae: Option<Cvae>,
    /// z1 on or zeroed.
    pub z1: Z1Mode,
}

impl Setup {
    /// Length of the shared policy's input.
    pub fn feature_len(&self) -> usize {
        super::shared_inputs(&self.grid)
    }
}

/// One episode in progress with its human: the world, the human's pending
/// proposal, and the history `z1` is encoded from.
pub struct Seat {
    /// The world.
    pub world: GridWorld,
    human: Box<dyn Human>,
    /// The randomness of the human and of the override.
    pub rng: ChaCha8Rng,
    pending: HumanAction,
    previous: Option<WindowStep>,
    z1: [f32; Z1_LEN],
    metrics: EpisodeMetrics,
}

impl Seat {
    /// A new episode on `layout` with `human`.
    pub fn new(grid: GridConfig, layout: &Layout, human: Box<dyn Human>, rng: ChaCha8Rng) -> Self {
        Self {
            world: GridWorld::new(grid, layout),
            human,
            rng,
            pending: None,
            previous: None,
            z1: [0.0; Z1_LEN],
            metrics: EpisodeMetrics::default(),
        }
    }

    /// Starts a new episode on `layout` with `human`, keeping the randomness.
    pub fn reset(&mut self, layout: &Layout, human: Box<dyn Human>) {
        self.world = GridWorld::new(*self.world.config(), layout);
        self.human = human;
        self.pending = None;
        self.previous = None;
        self.z1 = [0.0; Z1_LEN];
        self.metrics = EpisodeMetrics::default();
    }

    /// The human's pending proposal.
    pub fn pending(&self) -> HumanAction {
        self.pending
    }

    /// The `z1` the policy sees now.
    pub fn z1(&self) -> &[f32; Z1_LEN] {
        &self.z1
    }

    /// The metrics of the episode so far.
    pub fn metrics(&self) -> &EpisodeMetrics {
        &self.metrics
    }

    /// Steps the world with the agent's action against the pending proposal.
    pub fn step(&mut self, assist: &AssistConfig, agent: Action) -> AssistStep {
        let step = assist_step(&mut self.world, assist, self.pending, agent, &mut self.rng)
            .unwrap_or_else(|_| unreachable!("finished episodes are reset before they step"));
        self.metrics.record(&step);
        step
    }
}

/// Asks the seat's human for its proposal, updates `z1`, and writes the
/// shared policy's input into `out`.
pub struct Observer {
    surrogate: ActorCritic,
    cvae: Option<Cvae>,
    z1: Z1Mode,
    tape: Tape,
    grid_features: Vec<f32>,
}

impl Observer {
    /// An observer for `setup`.
    pub fn new(setup: &Setup) -> Self {
        Self {
            surrogate: setup.surrogate.clone(),
            cvae: setup.cvae.clone(),
            z1: setup.z1,
            tape: Tape::default(),
            grid_features: vec![0.0; setup.grid.feature_len()],
        }
    }

    /// Asks the human, encodes `z1`, writes `features ++ z1 ++ onehot(a_H + 1)`.
    pub fn observe(&mut self, seat: &mut Seat, out: &mut [f32]) {
        let human = seat.human.act(&seat.world, &mut seat.rng);
        seat.pending = human;
        write_features(&seat.world, &mut self.grid_features);
        let optimum = greedy(&self.surrogate, &mut self.tape, &self.grid_features);
        let step = WindowStep {
            error: error_class(human, optimum),
            human,
            features: self.grid_features.clone(),
        };
        if let Some(cvae) = &mut self.cvae {
            let first = seat.previous.take().unwrap_or_else(|| WindowStep {
                error: 3,
                human: None,
                features: step.features.clone(),
            });
            let z = cvae.encode(&[first, step.clone()]);
            seat.z1 = match self.z1 {
                Z1Mode::On => z,
                Z1Mode::Zeroed => [0.0; Z1_LEN],
            };
        }
        seat.previous = Some(step);
        write_assist_features(&seat.world, &seat.z1, human, out);
    }
}

/// N shared-autonomy episodes with simulated humans drawn from a pool,
/// auto-reset on freshly sampled layouts.
pub struct AssistVecEnv {
    grid: GridConfig,
    assist: AssistConfig,
    shaping: Option<f32>,
    pool: HumanPool,
    seats: Vec<Seat>,
    observer: Observer,
    feature_len: usize,
    features: Vec<f32>,
    terminal_features: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    finished: Vec<EpisodeMetrics>,
    /// With guidance: each seat's layout solved, and the advice.
    guide: Option<Guidance>,
}

/// What guided training keeps per seat.
struct Guidance {
    /// The exact planner's solution of the seat's layout.
    solutions: Vec<Option<Arc<Solution>>>,
    /// The advice for the current observations ([`advice`]).
    advice: Vec<u8>,
}

impl AssistVecEnv {
    /// `n` environments, each drawing its human from `pool` every episode.
    /// With `shaping: Some(γ)` the rewards PPO learns from get the
    /// potential-based term `c1·(γΦ(s') − Φ(s))` of the planner's potential
    /// (in the trial's R1 scale), which changes no optimal policy; episode
    /// returns stay the MDP's own. With `guided`, every layout is solved by
    /// the exact planner and [`VecEnvironment::advice`] gives the planner's
    /// advice ([`super::guide::advice`]).
    pub fn new(
        setup: &Setup,
        n: usize,
        seed: u64,
        pool: HumanPool,
        shaping: Option<f32>,
        guided: bool,
    ) -> Self {
        let feature_len = setup.feature_len();
        let mut seats = Vec::with_capacity(n);
        for i in 0..n {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(i as u64);
            let layout = Layout::sample(&setup.grid, &mut rng);
            let human = pool.draw(&mut rng);
            seats.push(Seat::new(setup.grid, &layout, human, rng));
        }
        let mut env = Self {
            grid: setup.grid,
            assist: setup.assist,
            shaping,
            pool,
            seats,
            observer: Observer::new(setup),
            feature_len,
            features: vec![0.0; n * feature_len],
            terminal_features: vec![0.0; n * feature_len],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            finished: vec![EpisodeMetrics::default(); n],
            guide: guided.then(|| Guidance {
                solutions: vec![None; n],
                advice: vec![0u8; n],
            }),
        };
        for i in 0..n {
            env.solve(i);
            env.observe(i);
        }
        env
    }

    /// Solves seat `i`'s new layout, when guided.
    fn solve(&mut self, i: usize) {
        if let Some(Guidance { solutions, .. }) = &mut self.guide {
            solutions[i] = Solution::solve(&self.seats[i].world, DEFAULT_STATE_LIMIT)
                .ok()
                .map(Arc::new);
        }
    }

    fn observe(&mut self, i: usize) {
        let f = self.feature_len;
        let seat = &mut self.seats[i];
        self.observer
            .observe(seat, &mut self.features[i * f..(i + 1) * f]);
        if let Some(Guidance {
            solutions,
            advice: masks,
        }) = &mut self.guide
        {
            masks[i] = solutions[i]
                .as_ref()
                .and_then(|s| s.optimal_actions(&seat.world))
                .map_or(0, |optimal| advice(optimal, seat.pending));
        }
    }
}

impl VecEnvironment for AssistVecEnv {
    fn num_envs(&self) -> usize {
        self.seats.len()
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
            let seat = &mut self.seats[i];
            let before = potential(&seat.world);
            let step = seat.step(&self.assist, agent);
            self.rewards[i] = step.reward as f32;
            if let Some(gamma) = self.shaping {
                let after = potential(&seat.world);
                let scale = self.assist.c1 * self.assist.r1_scale.factor();
                self.rewards[i] +=
                    (scale * (f64::from(gamma) * after as f64 - before as f64)) as f32;
            }
            self.terminated[i] = step.grid.terminated;
            self.truncated[i] = step.grid.truncated;
            if step.grid.done() {
                write_assist_features(
                    &seat.world,
                    &seat.z1,
                    None,
                    &mut self.terminal_features[i * f..(i + 1) * f],
                );
                self.finished[i] = seat.metrics;
                let layout = Layout::sample(&self.grid, &mut seat.rng);
                let human = self.pool.draw(&mut seat.rng);
                seat.reset(&layout, human);
                self.solve(i);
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
    fn advice(&self) -> Option<&[u8]> {
        self.guide.as_ref().map(|g| g.advice.as_slice())
    }
}
