//! The referee: plays a team against simulated humans on test layouts and
//! counts, against the exact planner, how often the agent follows.

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tandem_env::human::Preset;
use tandem_env::{
    DEFAULT_STATE_LIMIT, GridWorld, GuardRule, Layout, LoopGuard, Solution, Z1_LEN,
    human_action_index, write_features,
};
use tandem_models::ActorCritic;
use tandem_models::fused::Tape;

use crate::failure::{FailureCause, TraceStep, classify};
use crate::shared::{Observer, Seat, Setup};

use super::*;

/// One played episode.
#[derive(Debug, Clone, Default, Serialize)]
pub struct EpisodeResult {
    /// Steps (ticks, for the human alone).
    pub steps: u32,
    /// Steps with a proposal.
    pub ha_interactions: u32,
    /// Steps where the executed agent action was the human's.
    pub aa_followed: u32,
    /// Following, by whether the proposal was optimal.
    #[serde(flatten)]
    pub follow: FollowCounts,
    /// ΣR1, literal grid reward.
    pub r1: i64,
    /// ΣR2.
    pub r2: f64,
    /// Σ(c1·R1 + c2·R2) under the setup's scale.
    #[serde(rename = "return")]
    pub return_: f64,
    /// The exact planner's optimal grid return of the layout.
    pub optimum: i64,
    /// Reached the goal.
    pub success: bool,
    /// Why it did not, if it did not.
    pub failure: Option<FailureCause>,
    /// The agent's actions (the paper's AA sequence; the human's for the
    /// human alone).
    pub aa: Vec<i8>,
    /// The human's proposals (HA sequence, -1 for none).
    pub ha: Vec<i8>,
    /// The executed actions (-1 when nothing moved).
    pub executed: Vec<i8>,
}

/// One test: a layout, the human, and the seed of its randomness.
#[derive(Debug, Clone)]
pub struct TestEpisode {
    /// The start layout.
    pub layout: Layout,
    /// The human.
    pub human: Preset,
    /// Seeds the human and the override.
    pub seed: u64,
}

/// Layouts' exact solutions by their trees (`None`: too large to solve),
/// kept by a [`Referee`] and handed on to the next one.
pub type Solved = Vec<(Vec<u8>, Option<Arc<Solution>>)>;

/// Plays episodes of one setup, with the layouts' solutions cached.
pub struct Referee<'s> {
    setup: &'s Setup,
    guard: LoopGuard,
    trace: Vec<TraceStep>,
    observer: Observer,
    tape: Tape,
    features: Vec<f32>,
    grid_features: Vec<f32>,
    solved: Solved,
    /// The last episode's encoded `z1`, the next one's shuffled `z1`.
    donor: Vec<[f32; Z1_LEN]>,
}

impl<'s> Referee<'s> {
    /// A referee for `setup` whose agents choose under `rule`.
    pub fn new(setup: &'s Setup, rule: GuardRule) -> Self {
        Self {
            setup,
            guard: LoopGuard::new(rule, setup.grid),
            trace: Vec::new(),
            observer: Observer::new(setup),
            tape: Tape::default(),
            features: vec![0.0; setup.feature_len()],
            grid_features: vec![0.0; setup.grid.feature_len()],
            solved: Vec::new(),
            donor: Vec::new(),
        }
    }

    /// The same, starting from the solutions an earlier referee kept
    /// ([`Referee::into_solved`]), so those layouts are not solved again.
    #[must_use]
    pub fn with_solved(mut self, solved: Solved) -> Self {
        self.solved = solved;
        self
    }

    /// The solutions this referee kept.
    pub fn into_solved(self) -> Solved {
        self.solved
    }

    /// The layout's solution, solved once however many teams and humans
    /// play it.
    fn solution(&mut self, world: &GridWorld) -> Option<Arc<Solution>> {
        let trees = world.initial_trees();
        if let Some((_, s)) = self.solved.iter().find(|(t, _)| t == trees) {
            return s.clone();
        }
        let s = Solution::solve(world, DEFAULT_STATE_LIMIT)
            .ok()
            .map(Arc::new);
        if self.solved.len() >= 512 {
            self.solved.clear();
        }
        self.solved.push((trees.to_vec(), s.clone()));
        s
    }

    /// Plays one episode with `team`.
    pub fn play(&mut self, team: Team<'_>, test: &TestEpisode) -> EpisodeResult {
        let mut rng = ChaCha8Rng::seed_from_u64(test.seed);
        rng.set_stream(7);
        let mut seat = Seat::new(self.setup.grid, &test.layout, test.human.build(), rng);
        seat.identify(test.human.index());
        // A shuffled z1 reads the previous episode this referee played.
        seat.set_donor(std::mem::take(&mut self.donor));
        let solution = self.solution(&seat.world);
        let mut out = EpisodeResult {
            optimum: solution.as_ref().map_or(0, |s| s.optimal_return()),
            ..EpisodeResult::default()
        };
        self.trace.clear();
        match team {
            Team::HumanAlone => self.play_alone(&mut seat, &mut out),
            _ => self.play_team(team, solution.as_deref(), &mut seat, &mut out),
        }
        out.failure = classify(&self.trace, out.success);
        self.donor = seat.take_trace();
        out
    }

    /// The human's actions executed; an idle tick moves nothing and counts.
    fn play_alone(&mut self, seat: &mut Seat, out: &mut EpisodeResult) {
        let setup = self.setup;
        while !seat.world.is_done() && out.steps < 2 * setup.grid.max_steps {
            out.steps += 1;
            self.observer.observe(seat, &mut self.features);
            let human = seat.pending();
            out.ha.push(human_action_index(human));
            let Some(a) = human else {
                out.aa.push(-1);
                out.executed.push(-1);
                continue;
            };
            let from = seat.world.position();
            let grid_step = seat
                .world
                .step(a)
                .unwrap_or_else(|_| unreachable!("the loop stops when the episode ends"));
            self.trace.push(TraceStep {
                from,
                action: a,
                event: grid_step.event,
            });
            out.aa.push(a as i8);
            out.executed.push(a as i8);
            out.ha_interactions += 1;
            out.aa_followed += 1;
            out.r1 += i64::from(grid_step.reward);
            out.r2 += 1.0;
            out.return_ += setup.assist.reward(grid_step.reward, 1.0);
            out.success |= grid_step.success();
        }
    }

    /// An agent decides each step; its following is scored against the
    /// optimal actions of `solution`.
    fn play_team(
        &mut self,
        team: Team<'_>,
        solution: Option<&Solution>,
        seat: &mut Seat,
        out: &mut EpisodeResult,
    ) {
        let setup = self.setup;
        self.guard.reset();
        while !seat.world.is_done() {
            if matches!(team, Team::Masked(_)) {
                self.observer.observe_masked(seat, &mut self.features);
            } else {
                self.observer.observe(seat, &mut self.features);
            }
            let human = seat.pending();
            let optimal = solution.and_then(|s| s.optimal_actions(&seat.world));
            let preference = match team {
                Team::HumanAlone => unreachable!("played by play_alone"),
                Team::Shared(net) => logits(net, &mut self.tape, &self.features),
                Team::Masked(net) => logits(net, &mut self.tape, &self.features),
                Team::AgentAlone => {
                    write_features(&seat.world, &mut self.grid_features);
                    logits(&setup.surrogate, &mut self.tape, &self.grid_features)
                }
                Team::Copilot(alpha) => {
                    write_features(&seat.world, &mut self.grid_features);
                    copilot(
                        &setup.surrogate,
                        &mut self.tape,
                        &self.grid_features,
                        human,
                        alpha,
                    )
                }
            };
            let from = seat.world.position();
            let agent = self.guard.choose(from, &preference);
            if let (Some(h), Some(best)) = (human, optimal) {
                out.follow.record(best, h, agent);
            }
            let step = seat.step(&setup.assist, agent);
            self.guard.record(from, step.executed, step.grid.event);
            self.trace.push(TraceStep {
                from,
                action: step.executed,
                event: step.grid.event,
            });
            out.aa.push(agent as i8);
            out.ha.push(human_action_index(human));
            out.executed.push(step.executed as i8);
            out.r1 += i64::from(step.grid.reward);
            out.r2 += step.r2;
        }
        let m = seat.metrics();
        out.steps = m.steps;
        out.ha_interactions = m.ha_interactions;
        out.aa_followed = m.aa_followed;
        out.return_ = m.return_;
        out.success = m.success;
    }
}

/// A network's action logits for one feature row.
fn logits(net: &ActorCritic, tape: &mut Tape, features: &[f32]) -> [f32; 4] {
    let row = net.actor().forward(net.params(), features, 1, tape);
    std::array::from_fn(|i| row[i])
}
