//! [`AssistVecEnv`]: N shared-autonomy episodes ([`Seat`]s of
//! `tandem_models::seat`) with simulated humans from a pool, auto-reset for
//! PPO.

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_env::{
    Action, AssistConfig, DEFAULT_STATE_LIMIT, EpisodeMetrics, GridConfig, Layout, Solution,
    potential, write_assist_features,
};
use tandem_models::seat::{Observer, Seat, Setup};

use super::guide::advice;
use crate::humans::HumanPool;
use crate::ppo::VecEnvironment;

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
            let (source, human) = pool.draw(&mut rng);
            let mut seat = Seat::new(setup.grid, &layout, human, rng);
            seat.identify(source.identity());
            seats.push(seat);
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
                .map_or(0, |optimal| advice(optimal, seat.pending()));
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
                    seat.z1(),
                    None,
                    &mut self.terminal_features[i * f..(i + 1) * f],
                );
                self.finished[i] = *seat.metrics();
                let layout = Layout::sample(&self.grid, &mut seat.rng);
                let (source, human) = self.pool.draw(&mut seat.rng);
                seat.reset(&layout, human);
                seat.identify(source.identity());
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
