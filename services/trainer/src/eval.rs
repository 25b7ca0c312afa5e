//! Scoring policies on the grid world against the exact planner.

use std::collections::HashSet;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tandem_env::human::GreedyPolicy;
use tandem_env::{GridConfig, GridWorld, GuardRule, Layout, LoopGuard, plan, write_features};

use crate::failure::{FailureCounts, TraceStep, classify};

/// How a policy did on a set of layouts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// Episodes played (one per layout).
    pub episodes: usize,
    /// Fraction that reached the goal.
    pub success_rate: f64,
    /// Mean of episode return / the exact planner's optimal return.
    pub return_ratio: f64,
    /// Mean episode length.
    pub mean_steps: f64,
    /// The episodes that did not reach the goal, by cause.
    #[serde(default)]
    pub failures: FailureCounts,
}

/// `n` distinct layouts from generator `seed` (fewer if the grid has fewer
/// than `n` distinct layouts to draw within 1000 tries each).
pub fn distinct_layouts(config: &GridConfig, n: usize, seed: u64) -> Vec<Layout> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut seen = HashSet::new();
    let mut out = Vec::with_capacity(n);
    for _ in 0..1000 * n {
        if out.len() == n {
            break;
        }
        let layout = Layout::sample(config, &mut rng);
        if seen.insert(layout.trees().to_vec()) {
            out.push(layout);
        }
    }
    out
}

/// Evaluation layouts with their optimal returns, planned once.
#[derive(Debug, Clone)]
pub struct EvalSet {
    config: GridConfig,
    layouts: Vec<Layout>,
    optima: Vec<f64>,
}

impl EvalSet {
    /// Plans every layout. A layout the planner cannot solve scores NaN.
    pub fn new(config: &GridConfig, layouts: Vec<Layout>) -> Self {
        let optima = layouts
            .iter()
            .map(|l| plan(&GridWorld::new(*config, l)).map_or(f64::NAN, |p| p.return_ as f64))
            .collect();
        Self {
            config: *config,
            layouts,
            optima,
        }
    }

    /// The layouts.
    pub fn layouts(&self) -> &[Layout] {
        &self.layouts
    }
}

/// Plays one greedy episode per layout, the policy's choices kept out of
/// loops by `rule`, and compares with the optimum.
pub fn evaluate<P: GreedyPolicy + ?Sized>(
    policy: &mut P,
    set: &EvalSet,
    rule: GuardRule,
) -> EvalSummary {
    let config = &set.config;
    let mut features = vec![0.0; config.feature_len()];
    let mut guard = LoopGuard::new(rule, *config);
    let mut trace = Vec::new();
    let mut summary = EvalSummary {
        episodes: set.layouts.len(),
        ..EvalSummary::default()
    };
    for (layout, &optimum) in set.layouts.iter().zip(&set.optima) {
        let mut world = GridWorld::new(*config, layout);
        guard.reset();
        trace.clear();
        let mut total = 0i64;
        let mut success = false;
        while !world.is_done() {
            write_features(&world, &mut features);
            let from = world.position();
            let action = guard.choose(from, &policy.preference(&features));
            let outcome = world
                .step(action)
                .unwrap_or_else(|_| unreachable!("the loop stops when the episode ends"));
            guard.record(from, action, outcome.event);
            trace.push(TraceStep {
                from,
                action,
                event: outcome.event,
            });
            total += i64::from(outcome.reward);
            success = outcome.success();
        }
        summary.failures.record(classify(&trace, success));
        summary.success_rate += f64::from(u8::from(success));
        summary.return_ratio += total as f64 / optimum;
        summary.mean_steps += f64::from(world.steps());
    }
    let n = set.layouts.len().max(1) as f64;
    summary.success_rate /= n;
    summary.return_ratio /= n;
    summary.mean_steps /= n;
    summary
}
