//! Checkpoints of Stage III: the policy as it stands, played greedily (under
//! the platform's loop guard) on fixed held-out layouts with fixed human
//! draws, every so many environment steps.
//!
//! Why: the training reward of a warm-started run starts high and rises a
//! few percent, and it is measured on sampled actions, so it says little
//! about how fast a run learns what the platform will execute. The
//! hypotheses about efficiency (H2, H3) are measured on this curve instead
//! (DESIGN §5): the same episodes at every checkpoint, so two runs' curves
//! differ only by what the runs learned.

use serde::{Deserialize, Serialize};
use tandem_env::GuardRule;
use tandem_env::human::Preset;
use tandem_models::ActorCritic;

use super::{HumanSource, Setup};
use crate::eval::distinct_layouts;
use crate::shaping::{Referee, Solved, Team, TestEpisode, score, test_episodes};

/// When and on what a run's checkpoints are played.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Checkpoints {
    /// Environment steps between two checkpoints (each is taken after the
    /// first update that reaches its step count; the last update always
    /// has one).
    pub every_steps: u64,
    /// Held-out layouts, each played with every training preset.
    pub layouts: usize,
    /// Seed of the layouts and of the humans' draws (a stream apart from
    /// the layouts training samples).
    pub seed: u64,
}

impl Default for Checkpoints {
    fn default() -> Self {
        Self {
            every_steps: 50_000,
            layouts: 50,
            seed: 3_000_000,
        }
    }
}

/// One checkpoint's figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Checkpoint {
    /// Environment steps trained when it was taken.
    pub steps: u64,
    /// Mean literal ΣR1 per episode.
    pub mean_r1: f64,
    /// Share of episodes that reached the goal.
    pub success_rate: f64,
    /// Mean ΣR1 over the mean exact optimum of the episodes.
    pub r1_ratio: f64,
}

/// Plays the checkpoints of one run.
pub struct Judge {
    setup: Setup,
    tests: Vec<TestEpisode>,
    every: u64,
    next: u64,
    /// The layouts' solutions, solved at the first checkpoint only.
    solved: Solved,
}

impl Judge {
    /// A judge for `checkpoints` of a run with `humans` on `setup`: the
    /// presets among the training humans, or all four if none is a preset
    /// (a replay or the human-blind source).
    pub fn new(checkpoints: &Checkpoints, setup: &Setup, humans: &[HumanSource]) -> Self {
        // Each preset once, in the order the run first lists it.
        let mut presets: Vec<Preset> = Vec::new();
        for h in humans {
            if let HumanSource::Preset(p) = h
                && !presets.contains(p)
            {
                presets.push(*p);
            }
        }
        if presets.is_empty() {
            presets = Preset::ALL.to_vec();
        }
        let layouts = distinct_layouts(&setup.grid, checkpoints.layouts, checkpoints.seed);
        let every = checkpoints.every_steps.max(1);
        Self {
            setup: setup.clone(),
            tests: test_episodes(&layouts, &presets, checkpoints.seed + 1),
            every,
            next: every,
            solved: Solved::new(),
        }
    }

    /// The checkpoint of `net` after `steps`, if one is due.
    pub fn due(&mut self, steps: u64, net: &ActorCritic) -> Option<Checkpoint> {
        if steps < self.next {
            return None;
        }
        self.next = (steps / self.every + 1) * self.every;
        Some(self.play(steps, net))
    }

    /// Plays `net` on the judge's episodes (a fresh referee each time, so
    /// every checkpoint plays them alike; only the solutions carry over).
    pub fn play(&mut self, steps: u64, net: &ActorCritic) -> Checkpoint {
        let mut referee = Referee::new(&self.setup, GuardRule::default())
            .with_solved(std::mem::take(&mut self.solved));
        let rows = score(&mut referee, Team::Shared(net), &self.tests);
        self.solved = referee.into_solved();
        let episodes: usize = rows.iter().map(|r| r.episodes).sum();
        let weighted = |f: fn(&crate::shaping::ShapingRow) -> f64| {
            rows.iter().map(|r| f(r) * r.episodes as f64).sum::<f64>() / episodes.max(1) as f64
        };
        Checkpoint {
            steps,
            mean_r1: weighted(|r| r.mean_r1),
            success_rate: weighted(|r| r.success_rate),
            r1_ratio: weighted(|r| r.mean_r1) / weighted(|r| r.mean_optimum),
        }
    }
}
