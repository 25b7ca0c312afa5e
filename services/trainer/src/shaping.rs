//! Scoring shared autonomy (DESIGN §3, §5 Stage IV): who decides the executed
//! action, and how much of the human's good advice it takes.
//!
//! A follow rate alone mostly measures how often a human happens to agree with
//! any good policy, so every shared policy is scored with the *shaping
//! metrics* — `follow | optimal` (on steps whose `a_H` the exact planner calls
//! optimal, ties included, the share where `a_A == a_H`) and `follow | not
//! optimal` — and ΣR1, ΣR2 apart, beside three teams on the same episodes
//! (same layouts, same human seeds):
//! - the human alone (its actions executed; an idle step moves nothing and
//!   counts, as in a manual trial, up to `2 · max_steps` ticks; the machine
//!   does what the human asks, so `R2 = 1` on every proposal),
//! - the human-blind Stage I policy (the agent alone),
//! - the copilot of Reddy, Dragan and Levine (RSS 2018): of the Stage I
//!   policy's actions keep those whose probability is at least `(1 − α)` times
//!   the best one's and execute the kept action closest to the human's (no
//!   proposal: the best); no training, `α` chosen on validation layouts
//!   that are never test layouts ([`validation_for`]).
//!
//! Every agent acts through a [`LoopGuard`](tandem_env::LoopGuard) of the
//! comparison's rule; each team's ΣR1 against π_sh's is a paired difference
//! over the common episodes ([`MemberEffect`]), and unfinished episodes are
//! counted by cause apart from the regret on finished ones.

mod referee;

use serde::Serialize;
use tandem_env::human::Preset;
use tandem_env::{
    Action, DEFAULT_STATE_LIMIT, GridConfig, GridWorld, GuardRule, HumanAction, Layout, Solution,
    cosine,
};
use tandem_models::ActorCritic;
use tandem_models::fused::Tape;

use crate::eval::distinct_layouts;
use crate::failure::FailureCounts;
use crate::ppo::log_softmax;
use crate::shared::Setup;
use crate::stats::Effect;

pub use referee::{EpisodeResult, Referee, Solved, TestEpisode};

/// Seed of the validation layouts the copilot's α is chosen on (plus a
/// run's seed), never the test layouts.
pub const VALIDATION_SEED: u64 = 50_000;

/// The α values the copilot is tried with.
pub const COPILOT_ALPHAS: [f64; 8] = [0.1, 0.3, 0.5, 0.7, 0.9, 0.97, 0.99, 0.999];

/// Who decides the executed action.
#[derive(Debug, Clone, Copy)]
pub enum Team<'a> {
    /// A shared policy `π_sh` (greedy) on `features ++ z1 ++ onehot(a_H + 1)`.
    Shared(&'a ActorCritic),
    /// The same shared policy shown "no action" whatever the human proposes,
    /// in its input and in the history its `z1` is encoded from: what the
    /// policy does without `a_H` (a human-blind twin on the same episodes).
    Masked(&'a ActorCritic),
    /// The human's actions are executed.
    HumanAlone,
    /// The Stage I policy, blind to the human.
    AgentAlone,
    /// Reddy et al.'s copilot over the Stage I policy with this `α`.
    Copilot(f64),
}

impl Team<'_> {
    /// Whether the team has an agent whose following can be measured.
    fn has_agent(&self) -> bool {
        !matches!(self, Team::HumanAlone)
    }

    /// A stable name: `shared`, `masked`, `human_alone`, `agent_alone`,
    /// `copilot`.
    pub fn key(&self) -> &'static str {
        match self {
            Team::Shared(_) => "shared",
            Team::Masked(_) => "masked",
            Team::HumanAlone => "human_alone",
            Team::AgentAlone => "agent_alone",
            Team::Copilot(_) => "copilot",
        }
    }

    /// A name for people (the copilot's with its α).
    pub fn label(&self) -> String {
        match self {
            Team::Shared(_) => "π_sh".to_owned(),
            Team::Masked(_) => "π_sh, a_H masked".to_owned(),
            Team::HumanAlone => "human alone".to_owned(),
            Team::AgentAlone => "agent alone".to_owned(),
            Team::Copilot(alpha) => format!("copilot α={alpha}"),
        }
    }
}

/// How often an agent took the human's proposals, split by whether the
/// exact planner calls them optimal (ties count).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FollowCounts {
    /// Proposals the exact planner calls optimal.
    pub optimal_proposals: u32,
    /// … of which followed.
    pub followed_optimal: u32,
    /// Proposals that are not optimal.
    pub other_proposals: u32,
    /// … of which followed.
    pub followed_other: u32,
}

impl FollowCounts {
    /// Counts one step with a proposal, given the state's optimal actions.
    pub fn record(&mut self, optimal: [bool; 4], human: Action, agent: Action) {
        let followed = u32::from(agent == human);
        if optimal[human.index()] {
            self.optimal_proposals += 1;
            self.followed_optimal += followed;
        } else {
            self.other_proposals += 1;
            self.followed_other += followed;
        }
    }

    /// Adds another episode's counts.
    pub fn add(&mut self, other: &FollowCounts) {
        self.optimal_proposals += other.optimal_proposals;
        self.followed_optimal += other.followed_optimal;
        self.other_proposals += other.other_proposals;
        self.followed_other += other.followed_other;
    }

    /// `follow | optimal`, `None` without optimal proposals.
    pub fn follow_optimal(&self) -> Option<f64> {
        (self.optimal_proposals > 0)
            .then(|| f64::from(self.followed_optimal) / f64::from(self.optimal_proposals))
    }

    /// `follow | not optimal`, `None` without such proposals.
    pub fn follow_not_optimal(&self) -> Option<f64> {
        (self.other_proposals > 0)
            .then(|| f64::from(self.followed_other) / f64::from(self.other_proposals))
    }
}

/// One step of a trial played elsewhere (an orchestrator's), as its record
/// tells it: the state the actors acted in, the trees after, the actions.
#[derive(Debug, Clone, PartialEq)]
pub struct PlayedStep {
    /// End effector `(sector, ring)` before the step.
    pub position: (u16, u16),
    /// Payload before the step.
    pub payload: u8,
    /// Trees per cell after the step.
    pub trees_after: Vec<u8>,
    /// `a_H`.
    pub human: HumanAction,
    /// `a_A`, if the trial had an agent.
    pub agent: Option<Action>,
}

/// The follow counts of a played trial from its start layout and its steps;
/// `None` when the layout cannot be planned.
pub fn trial_follow_counts(start: &GridWorld, steps: &[PlayedStep]) -> Option<FollowCounts> {
    let solution = Solution::solve(start, DEFAULT_STATE_LIMIT).ok()?;
    let mut world = start.clone();
    let mut trees = start.trees().to_vec();
    let mut counts = FollowCounts::default();
    for step in steps {
        let (s, r) = step.position;
        world.set_state(&trees, s, r, step.payload);
        if let (Some(h), Some(a), Some(best)) =
            (step.human, step.agent, solution.optimal_actions(&world))
        {
            counts.record(best, h, a);
        }
        trees.clone_from(&step.trees_after);
    }
    Some(counts)
}

/// The copilot's preference over the four actions: the Stage I policy's
/// actions whose probability is at least `(1 − α)` times the best one's come
/// first, closest to the human's first (cosine, then probability); the rest
/// after them by probability. Without a proposal: the policy's own order. Its
/// first action is the copilot's choice; a [`LoopGuard`](tandem_env::LoopGuard)
/// reads the rest.
pub fn copilot(
    surrogate: &ActorCritic,
    tape: &mut Tape,
    grid_features: &[f32],
    human: HumanAction,
    alpha: f64,
) -> [f32; 4] {
    let logits = surrogate
        .actor()
        .forward(surrogate.params(), grid_features, 1, tape);
    let mut lp = [0.0f32; 4];
    log_softmax(logits, &mut lp);
    let best = lp.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let floor = f64::from(best) + (1.0 - alpha).max(1e-12).ln();
    // Sort keys, larger first: kept, closeness to the human, probability.
    let key = |i: usize| {
        let kept = human.is_some() && f64::from(lp[i]) >= floor;
        let closeness = human.map_or(0.0, |h| cosine(Action::ALL[i], h));
        (kept, if kept { closeness } else { 0.0 }, lp[i])
    };
    let mut order = [0usize, 1, 2, 3];
    order.sort_by(|&a, &b| {
        let (ka, kb) = (key(a), key(b));
        kb.0.cmp(&ka.0)
            .then(kb.1.total_cmp(&ka.1))
            .then(kb.2.total_cmp(&ka.2))
            .then(a.cmp(&b))
    });
    let mut preference = [0.0f32; 4];
    for (rank, &i) in order.iter().enumerate() {
        preference[i] = (4 - rank) as f32;
    }
    preference
}

/// Means over the episodes of one team with one human.
#[derive(Debug, Clone, Serialize)]
pub struct ShapingRow {
    /// Who decided ([`Team::key`]).
    pub team: &'static str,
    /// The same for people ([`Team::label`]).
    pub label: String,
    /// The human.
    pub human: Preset,
    /// Episodes played.
    pub episodes: usize,
    /// Fraction that reached the goal.
    pub success_rate: f64,
    /// Mean steps.
    pub mean_steps: f64,
    /// Mean proposals per episode.
    pub mean_ha_interactions: f64,
    /// Mean steps the agent followed.
    pub mean_aa_followed: f64,
    /// Σ followed optimal / Σ optimal proposals; `None` without an agent or
    /// without such proposals.
    pub follow_optimal: Option<f64>,
    /// Σ followed non-optimal / Σ non-optimal proposals.
    pub follow_not_optimal: Option<f64>,
    /// Optimal proposals seen.
    pub optimal_proposals: u32,
    /// Non-optimal proposals seen.
    pub other_proposals: u32,
    /// Mean ΣR1 (literal).
    pub mean_r1: f64,
    /// Mean ΣR2.
    pub mean_r2: f64,
    /// Mean Σ(c1·R1 + c2·R2).
    pub mean_return: f64,
    /// Standard deviation of the return over episodes.
    pub sd_return: f64,
    /// Mean ΣR1 / optimum.
    pub r1_ratio: f64,
    /// Mean exact optimum of the episodes' layouts.
    pub mean_optimum: f64,
    /// The shortfall of mean ΣR1 from the mean optimum on finished episodes,
    /// Σ(optimum − ΣR1) over them / all episodes …
    pub regret_finished: f64,
    /// … and on unfinished ones: `mean_optimum − mean_r1` is their sum.
    pub regret_failed: f64,
    /// Unfinished episodes by cause, with the rate's interval.
    pub failures: FailureCounts,
    /// `follow | optimal` per episode, averaged over the episodes with such a
    /// proposal (the pooled rate weighs a long episode more).
    pub episode_follow_optimal: Option<f64>,
    /// `follow | not optimal` per episode, likewise.
    pub episode_follow_not_optimal: Option<f64>,
    /// Every episode.
    pub results: Vec<EpisodeResult>,
}

impl ShapingRow {
    /// Summarises `results`.
    pub fn new(team: Team<'_>, human: Preset, results: Vec<EpisodeResult>) -> Self {
        let has_agent = team.has_agent();
        let n = results.len().max(1) as f64;
        let sum = |f: &dyn Fn(&EpisodeResult) -> f64| results.iter().map(f).sum::<f64>();
        let mut follow = FollowCounts::default();
        let mut failures = FailureCounts::default();
        for r in &results {
            follow.add(&r.follow);
            failures.record(r.failure);
        }
        let per_episode = |rate: &dyn Fn(&FollowCounts) -> Option<f64>| {
            let rates: Vec<f64> = results.iter().filter_map(|r| rate(&r.follow)).collect();
            (has_agent && !rates.is_empty()).then(|| rates.iter().sum::<f64>() / rates.len() as f64)
        };
        let regret = |finished: bool| {
            sum(&|r| {
                if r.success == finished {
                    (r.optimum - r.r1) as f64
                } else {
                    0.0
                }
            }) / n
        };
        let mean_return = sum(&|r| r.return_) / n;
        let var = sum(&|r| (r.return_ - mean_return).powi(2)) / (n - 1.0).max(1.0);
        Self {
            team: team.key(),
            label: team.label(),
            human,
            episodes: results.len(),
            success_rate: sum(&|r| f64::from(u8::from(r.success))) / n,
            mean_steps: sum(&|r| f64::from(r.steps)) / n,
            mean_ha_interactions: sum(&|r| f64::from(r.ha_interactions)) / n,
            mean_aa_followed: sum(&|r| f64::from(r.aa_followed)) / n,
            follow_optimal: follow.follow_optimal().filter(|_| has_agent),
            follow_not_optimal: follow.follow_not_optimal().filter(|_| has_agent),
            optimal_proposals: follow.optimal_proposals,
            other_proposals: follow.other_proposals,
            mean_r1: sum(&|r| r.r1 as f64) / n,
            mean_r2: sum(&|r| r.r2) / n,
            mean_return,
            sd_return: var.sqrt(),
            r1_ratio: sum(&|r| {
                if r.optimum > 0 {
                    r.r1 as f64 / r.optimum as f64
                } else {
                    0.0
                }
            }) / n,
            mean_optimum: sum(&|r| r.optimum as f64) / n,
            regret_finished: regret(true),
            regret_failed: regret(false),
            failures,
            episode_follow_optimal: per_episode(&FollowCounts::follow_optimal),
            episode_follow_not_optimal: per_episode(&FollowCounts::follow_not_optimal),
            results,
        }
    }
}

/// Trees per cell (`[sector][ring]`) of the Stage IV start layout on the
/// default grid: like the paper's one start layout, its optimal episode
/// (26 steps) cuts in five cells on three trips from storage and back
/// (in sector 2 the arm must clear ring 1 before it reaches ring 2).
pub const STAGE_FOUR_TREES: [[i64; 3]; 8] = [
    [0, 0, 0],
    [0, 0, 0],
    [0, 2, 2],
    [0, 2, 0],
    [0, 0, 0],
    [0, 3, 0],
    [0, 0, 1],
    [0, 0, 0],
];

/// The Stage IV start layout ([`STAGE_FOUR_TREES`]) on `grid`, which must
/// be the default grid's shape (8 sectors, 3 rings).
///
/// # Errors
/// [`tandem_env::LayoutError`] on a grid of another shape.
pub fn stage_four_layout(grid: &GridConfig) -> Result<Layout, tandem_env::LayoutError> {
    let nested: Vec<Vec<i64>> = STAGE_FOUR_TREES.iter().map(|s| s.to_vec()).collect();
    Layout::from_nested(grid, &nested)
}

/// The test episodes: every layout once per human, each with its own seed.
pub fn test_episodes(layouts: &[Layout], humans: &[Preset], seed: u64) -> Vec<TestEpisode> {
    let mut out = Vec::with_capacity(layouts.len() * humans.len());
    for (h, &human) in humans.iter().enumerate() {
        for (i, layout) in layouts.iter().enumerate() {
            out.push(TestEpisode {
                layout: layout.clone(),
                human,
                seed: seed
                    .wrapping_mul(1_000_003)
                    .wrapping_add((h * 100_000 + i) as u64),
            });
        }
    }
    out
}

/// Validation episodes for `tests`: as many distinct layouts as the tests
/// have episodes per human (so ten tests on one fixed layout are validated
/// on ten layouts), drawn from `seed` and never one of the tests' layouts,
/// each with every human of the tests.
pub fn validation_for(grid: &GridConfig, tests: &[TestEpisode], seed: u64) -> Vec<TestEpisode> {
    let mut humans: Vec<Preset> = Vec::new();
    let mut taken: Vec<&[u8]> = Vec::new();
    for t in tests {
        if !humans.contains(&t.human) {
            humans.push(t.human);
        }
        if !taken.contains(&t.layout.trees()) {
            taken.push(t.layout.trees());
        }
    }
    let want = taken.len().max(tests.len() / humans.len().max(1));
    let layouts: Vec<Layout> = distinct_layouts(grid, want + taken.len(), seed)
        .into_iter()
        .filter(|l| !taken.contains(&l.trees()))
        .take(want)
        .collect();
    test_episodes(&layouts, &humans, seed)
}

/// Plays `tests` with `team` and summarises them per human, in the order the
/// humans first appear.
pub fn score(referee: &mut Referee<'_>, team: Team<'_>, tests: &[TestEpisode]) -> Vec<ShapingRow> {
    let mut humans: Vec<Preset> = Vec::new();
    for t in tests {
        if !humans.contains(&t.human) {
            humans.push(t.human);
        }
    }
    // Played layout by layout, so each layout is solved once however many
    // humans play it (the referee keeps a bounded cache of solutions).
    let mut order: Vec<usize> = (0..tests.len()).collect();
    order.sort_by(|&a, &b| tests[a].layout.trees().cmp(tests[b].layout.trees()));
    let mut played: Vec<Option<EpisodeResult>> = vec![None; tests.len()];
    for i in order {
        played[i] = Some(referee.play(team, &tests[i]));
    }
    humans
        .into_iter()
        .map(|human| {
            let results = tests
                .iter()
                .zip(&mut played)
                .filter(|(t, _)| t.human == human)
                .filter_map(|(_, r)| r.take())
                .collect();
            ShapingRow::new(team, human, results)
        })
        .collect()
}

/// The copilot's α with the highest mean return over `validation`, never
/// the test episodes.
pub fn best_copilot_alpha(referee: &mut Referee<'_>, validation: &[TestEpisode]) -> f64 {
    let mut best: Option<(f64, f64)> = None;
    for alpha in COPILOT_ALPHAS {
        let rows = score(referee, Team::Copilot(alpha), validation);
        let total: f64 = rows.iter().map(|r| r.mean_return * r.episodes as f64).sum();
        if best.is_none_or(|(_, t)| total > t) {
            best = Some((alpha, total));
        }
    }
    best.map_or(COPILOT_ALPHAS[0], |(alpha, _)| alpha)
}

/// The shared team against one of its members with one human: ΣR1 per
/// episode, paired over the common episodes.
#[derive(Debug, Clone, Serialize)]
pub struct MemberEffect {
    /// The human.
    pub human: Preset,
    /// The member ([`Team::key`]: `human_alone`, `agent_alone`, `copilot`).
    pub member: &'static str,
    /// Mean ΣR1 of π_sh minus the member's, with its 95 % t interval over
    /// the episodes.
    pub effect: Effect,
    /// `beats` (the interval above 0), `loses` (below), `tie` (0 inside).
    pub verdict: &'static str,
}

/// A shared policy beside its three baselines on the same tests.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// How every agent turned its preferences into actions.
    pub guard: GuardRule,
    /// The copilot's α, chosen on the validation episodes.
    pub copilot_alpha: f64,
    /// Rows: the shared policy, the same policy with `a_H` masked, the human
    /// alone, the agent alone, the copilot; each per human.
    pub rows: Vec<ShapingRow>,
    /// π_sh against each member, per human.
    pub members: Vec<MemberEffect>,
}

impl Comparison {
    /// The row of `team` with `human`.
    pub fn row(&self, team: &str, human: Preset) -> Option<&ShapingRow> {
        self.rows
            .iter()
            .find(|r| r.team == team && r.human == human)
    }
}

/// Scores `policy` and the three baselines on `tests`, every agent choosing
/// under `rule`; the copilot's α is chosen on `validation`.
pub fn compare(
    setup: &Setup,
    policy: &ActorCritic,
    tests: &[TestEpisode],
    validation: &[TestEpisode],
    rule: GuardRule,
) -> Comparison {
    let mut referee = Referee::new(setup, rule);
    let copilot_alpha = best_copilot_alpha(&mut referee, validation);
    let mut rows = Vec::new();
    for team in [
        Team::Shared(policy),
        Team::Masked(policy),
        Team::HumanAlone,
        Team::AgentAlone,
        Team::Copilot(copilot_alpha),
    ] {
        rows.extend(score(&mut referee, team, tests));
    }
    let mut members = Vec::new();
    for shared in rows.iter().filter(|r| r.team == "shared") {
        for member in ["human_alone", "agent_alone", "copilot"] {
            let Some(other) = rows
                .iter()
                .find(|r| r.team == member && r.human == shared.human)
            else {
                continue;
            };
            let r1 = |row: &ShapingRow| row.results.iter().map(|r| r.r1 as f64).collect::<Vec<_>>();
            let effect = Effect::paired(&r1(shared), &r1(other));
            let verdict = if effect.low > 0.0 {
                "beats"
            } else if effect.high < 0.0 {
                "loses"
            } else {
                "tie"
            };
            members.push(MemberEffect {
                human: shared.human,
                member,
                effect,
                verdict,
            });
        }
    }
    Comparison {
        guard: rule,
        copilot_alpha,
        rows,
        members,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_env::Event;

    #[test]
    fn the_stage_four_layout_is_a_26_step_episode_of_three_trips_to_five_cells() {
        let grid = GridConfig::default();
        let layout = stage_four_layout(&grid).unwrap();
        let mut world = GridWorld::new(grid, &layout);
        let plan = Solution::solve(&world, DEFAULT_STATE_LIMIT).unwrap().plan();
        let (mut stores, mut cut_cells) = (0, Vec::new());
        for &a in &plan.actions {
            let outcome = world.step(a).unwrap();
            match outcome.event {
                Event::Store | Event::Goal => stores += 1,
                Event::Cut => cut_cells.push(world.position()),
                _ => {}
            }
        }
        assert!(world.is_done(), "the plan reaches the goal");
        assert_eq!(plan.actions.len(), 26, "{:?}", plan.actions);
        assert_eq!(stores, 3, "three trips");
        cut_cells.sort_unstable();
        cut_cells.dedup();
        assert_eq!(cut_cells.len(), 5, "five tree cells: {cut_cells:?}");
        assert!(stage_four_layout(&GridConfig { n_c: 6, ..grid }).is_err());
    }
}
