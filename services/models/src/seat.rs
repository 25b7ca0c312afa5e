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

/// How `z1` reaches the policy: the encoder's code, or one of the arms
/// that measure what it adds (DESIGN §5, "Hypotheses").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Z1Mode {
    /// The encoder's `z1`.
    On,
    /// Encoded but zeroed before the policy sees it (the paper's ablation).
    Zeroed,
    /// The encoder's `z1` of another episode, step for step: the seat's
    /// previous episode (another human draw), so `z1` keeps its values but
    /// loses its tie to the human who is proposing.
    Shuffled,
    /// No encoder: a one-hot of who the human is ([`Seat::identify`]), the
    /// upper bound of what any `z1` could tell the policy.
    Oracle,
}

impl Z1Mode {
    /// Every mode, in the order of its name list.
    pub const ALL: [Z1Mode; 4] = [Z1Mode::On, Z1Mode::Zeroed, Z1Mode::Shuffled, Z1Mode::Oracle];

    /// Its name (as in JSON).
    pub fn name(self) -> &'static str {
        match self {
            Z1Mode::On => "on",
            Z1Mode::Zeroed => "zeroed",
            Z1Mode::Shuffled => "shuffled",
            Z1Mode::Oracle => "oracle",
        }
    }
}

impl std::fmt::Display for Z1Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is no [`Z1Mode`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown z1 mode {0:?}: expected on, zeroed, shuffled or oracle")]
pub struct UnknownZ1Mode(pub String);

impl std::str::FromStr for Z1Mode {
    type Err = UnknownZ1Mode;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Z1Mode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| UnknownZ1Mode(s.to_owned()))
    }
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
    /// Who the human is, for [`Z1Mode::Oracle`].
    identity: Option<usize>,
    /// This episode's encoded `z1`, step by step, and the previous
    /// episode's, for [`Z1Mode::Shuffled`].
    trace: Vec<[f32; Z1_LEN]>,
    donor: Vec<[f32; Z1_LEN]>,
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
            identity: None,
            trace: Vec::new(),
            donor: Vec::new(),
            metrics: EpisodeMetrics::default(),
        }
    }

    /// Starts a new episode on `layout` with `human`, keeping the randomness;
    /// the episode that ends becomes the donor of a shuffled `z1`, and the
    /// new human is unidentified until [`Seat::identify`].
    pub fn reset(&mut self, layout: &Layout, human: Box<dyn Human>) {
        self.world = GridWorld::new(*self.world.config(), layout);
        self.human = human;
        self.pending = None;
        self.history.clear();
        self.z1 = [0.0; Z1_LEN];
        self.identity = None;
        if !self.trace.is_empty() {
            self.donor = std::mem::take(&mut self.trace);
        }
        self.metrics = EpisodeMetrics::default();
    }

    /// Says who the human is: an index below [`Z1_LEN`] (its one-hot is the
    /// `z1` of [`Z1Mode::Oracle`]).
    ///
    /// # Panics
    /// If `identity >= Z1_LEN`: a programming error.
    pub fn identify(&mut self, identity: usize) {
        assert!(identity < Z1_LEN, "a human identity is below {Z1_LEN}");
        self.identity = Some(identity);
    }

    /// Gives the shuffled `z1` another episode's trace to read from (the
    /// seat's own previous episode, unless set).
    pub fn set_donor(&mut self, trace: Vec<[f32; Z1_LEN]>) {
        self.donor = trace;
    }

    /// This episode's encoded `z1`, step by step (kept only for the
    /// shuffled arm).
    pub fn take_trace(&mut self) -> Vec<[f32; Z1_LEN]> {
        std::mem::take(&mut self.trace)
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
        if self.z1 == Z1Mode::Oracle {
            seat.z1 = std::array::from_fn(|i| f32::from(u8::from(seat.identity == Some(i))));
        } else if let Some(cvae) = &mut self.cvae {
            let history = cvae.spec().history;
            if seat.history.len() != history {
                seat.history = History::new(history);
            }
            seat.history.push(step);
            let z = cvae.encode(seat.history.steps());
            seat.z1 = match self.z1 {
                Z1Mode::On => z,
                Z1Mode::Zeroed | Z1Mode::Oracle => [0.0; Z1_LEN],
                Z1Mode::Shuffled => {
                    let t = seat.trace.len();
                    seat.trace.push(z);
                    seat.donor
                        .get(t)
                        .or(seat.donor.last())
                        .copied()
                        .unwrap_or([0.0; Z1_LEN])
                }
            };
        }
        write_assist_features(&seat.world, &seat.z1, human, out);
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use tandem_env::human::Preset;

    use super::*;
    use crate::{ActorCriticSpec, CvaeSpec};

    fn setup(z1: Z1Mode) -> Setup {
        let grid = GridConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        Setup {
            grid,
            assist: AssistConfig::default(),
            surrogate: ActorCritic::new(ActorCriticSpec::paper(grid.feature_len()), &mut rng),
            cvae: Some(Cvae::new(CvaeSpec::paper(&grid), &mut rng)),
            z1,
        }
    }

    /// The z1 the policy reads at each of the first `steps` steps of one
    /// episode per seed in `seeds` (layout and randomness from the seed),
    /// played in turn on one seat, the agent alternating left and front.
    fn trace(z1: Z1Mode, human: Preset, seeds: &[u64], steps: usize) -> Vec<Vec<[f32; Z1_LEN]>> {
        let setup = setup(z1);
        let mut observer = Observer::new(&setup);
        let mut out = vec![0.0; setup.feature_len()];
        let grid = setup.grid;
        let mut seat = Seat::new(
            grid,
            &Layout::sample(&grid, &mut ChaCha8Rng::seed_from_u64(seeds[0])),
            human.build(),
            ChaCha8Rng::seed_from_u64(0),
        );
        let mut episodes = Vec::new();
        for &seed in seeds {
            let layout = Layout::sample(&grid, &mut ChaCha8Rng::seed_from_u64(seed));
            seat.reset(&layout, human.build());
            seat.rng = ChaCha8Rng::seed_from_u64(seed);
            seat.identify(human.index());
            let mut zs = Vec::new();
            for _ in 0..steps {
                observer.observe(&mut seat, &mut out);
                zs.push(*seat.z1());
                assert_eq!(
                    &out[grid.feature_len()..grid.feature_len() + Z1_LEN],
                    seat.z1()
                );
                seat.step(&setup.assist, Action::ALL[(zs.len() % 2) * 2]);
                if seat.world.is_done() {
                    break;
                }
            }
            episodes.push(zs);
        }
        episodes
    }

    #[test]
    fn the_oracle_shows_who_the_human_is_and_nothing_else() {
        for human in Preset::ALL {
            for z in trace(Z1Mode::Oracle, human, &[3, 4], 6).concat() {
                let mut want = [0.0; Z1_LEN];
                want[human.index()] = 1.0;
                assert_eq!(z, want, "{human}");
            }
        }
    }

    #[test]
    fn a_shuffled_z1_is_the_previous_episodes_step_for_step() {
        let seeds = [5, 6, 7];
        let on = trace(Z1Mode::On, Preset::Random, &seeds, 5);
        let shuffled = trace(Z1Mode::Shuffled, Preset::Random, &seeds, 5);
        // The first episode has no donor; each later one reads the last.
        assert!(shuffled[0].iter().all(|z| z == &[0.0; Z1_LEN]));
        for k in 1..seeds.len() {
            for (t, z) in shuffled[k].iter().enumerate() {
                let donor = &on[k - 1];
                assert_eq!(z, &donor[t.min(donor.len() - 1)], "episode {k} step {t}");
            }
        }
        // And it is not this episode's own z1.
        assert_ne!(shuffled[1], on[1]);
        // Zeroed shows zeros throughout.
        let zeroed = trace(Z1Mode::Zeroed, Preset::Random, &seeds, 5);
        assert!(zeroed.concat().iter().all(|z| z == &[0.0; Z1_LEN]));
    }

    #[test]
    fn z1_modes_parse_from_their_names() {
        for mode in Z1Mode::ALL {
            assert_eq!(mode.name().parse::<Z1Mode>(), Ok(mode));
            let json = serde_json::to_string(&mode).unwrap();
            assert_eq!(json, format!("\"{mode}\""));
        }
        assert!("oracular".parse::<Z1Mode>().is_err());
    }
}
