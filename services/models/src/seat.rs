//! One shared-autonomy episode with a simulated human ([`Seat`]) and the
//! [`Observer`] that turns it into the shared policy's input, as Stage III
//! trains on and Stage IV, the trainer's referee and the Python package's
//! `tandem/Assist-v0` play it.
//!
//! Each step the human proposes `a_H` for the current state; the encoder turns
//! the last `n_h` steps of `(error, a_H, state)` into `z1` (the window rule
//! of [`crate::window`]); the shared policy
//! reads `features ++ z1 ++ onehot(a_H + 1)`. The error is measured against
//! the Stage I policy, the surrogate optimum.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tandem_env::human::Human;
use tandem_env::{
    Action, AssistConfig, AssistStep, EpisodeMetrics, GridConfig, GridWorld, HumanAction, Layout,
    Z1_LEN, assist_step, write_assist_features, write_features,
};

use crate::fused::Tape;
use crate::{ActorCritic, Cvae, ErrorClass, Features, History, PAPER_HISTORY, WindowStep};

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
pub fn greedy(net: &ActorCritic, tape: &mut Tape, features: &[f32]) -> Action {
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
        Features::assist(self.grid).len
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
    history: History,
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
            history: History::new(PAPER_HISTORY),
            z1: [0.0; Z1_LEN],
            metrics: EpisodeMetrics::default(),
        }
    }

    /// Starts a new episode on `layout` with `human`, keeping the randomness.
    pub fn reset(&mut self, layout: &Layout, human: Box<dyn Human>) {
        self.world = GridWorld::new(*self.world.config(), layout);
        self.human = human;
        self.pending = None;
        self.history.clear();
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
        self.observe_as(seat, out, false);
    }

    /// Asks the human, but shows the policy "no action" instead of its
    /// proposal, in `onehot(a_H + 1)` and in the history `z1` is encoded
    /// from alike: the human-blind twin of a shared team. The seat keeps
    /// the real proposal (the override and `R2` read it).
    pub fn observe_masked(&mut self, seat: &mut Seat, out: &mut [f32]) {
        self.observe_as(seat, out, true);
    }

    fn observe_as(&mut self, seat: &mut Seat, out: &mut [f32], masked: bool) {
        let proposal = seat.human.act(&seat.world, &mut seat.rng);
        seat.pending = proposal;
        let human = if masked { None } else { proposal };
        write_features(&seat.world, &mut self.grid_features);
        let optimum = greedy(&self.surrogate, &mut self.tape, &self.grid_features);
        let step = WindowStep {
            error: ErrorClass::of(human, optimum),
            human,
            features: self.grid_features.clone(),
        };
        if let Some(cvae) = &mut self.cvae {
            let history = cvae.spec().history;
            if seat.history.len() != history {
                seat.history = History::new(history);
            }
            seat.history.push(step);
            let z = cvae.encode(seat.history.steps());
            seat.z1 = match self.z1 {
                Z1Mode::On => z,
                Z1Mode::Zeroed => [0.0; Z1_LEN],
            };
        }
        write_assist_features(&seat.world, &seat.z1, human, out);
    }
}
