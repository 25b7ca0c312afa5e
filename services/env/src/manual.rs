//! The manual trial (Stage II's recordings, DESIGN §5): the human alone. A
//! tick executes the human's action; when the human takes none nothing
//! moves and the tick still counts, so an idle human ends the trial after
//! [`manual_tick_limit`] ticks. The orchestrator's manual trials and the
//! trainer's offline recorder both step by these rules.

use crate::action::{Action, HumanAction};
use crate::config::GridConfig;
use crate::error::StepError;
use crate::event::StepOutcome;
use crate::grid::GridWorld;
use crate::metrics::EpisodeMetrics;

/// Ticks a manual trial may last: twice the steps of an episode.
pub fn manual_tick_limit(config: &GridConfig) -> u32 {
    2 * config.max_steps
}

/// One tick of a manual trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManualStep {
    /// The human's action (`None`: idle).
    pub human: HumanAction,
    /// The grid step, when the human acted.
    pub outcome: Option<StepOutcome>,
    /// Whether the trial ends truncated after this tick (the episode's own
    /// step limit, or the tick limit with the episode still running).
    pub truncated: bool,
}

/// Plays tick `tick` (from 0) of a manual trial.
///
/// # Errors
/// [`StepError::EpisodeOver`] once the episode has ended.
pub fn manual_step(
    world: &mut GridWorld,
    human: HumanAction,
    tick: u32,
) -> Result<ManualStep, StepError> {
    if world.is_done() {
        return Err(StepError::EpisodeOver {
            steps: world.steps(),
        });
    }
    let outcome = human.map(|a| world.step(a)).transpose()?;
    let truncated = outcome.is_some_and(|o| o.truncated)
        || (!world.is_done() && tick + 1 >= manual_tick_limit(world.config()));
    Ok(ManualStep {
        human,
        outcome,
        truncated,
    })
}

impl EpisodeMetrics {
    /// Adds one manual tick, with the surrogate's `suggestion` (counted as
    /// followed when it equals the human's action) and its shared `reward`.
    pub fn record_manual(&mut self, step: &ManualStep, suggestion: Option<Action>, reward: f64) {
        self.steps += 1;
        if let Some(h) = step.human {
            self.ha_interactions += 1;
            self.aa_followed += u32::from(suggestion == Some(h));
        }
        self.return_ += reward;
        self.score += step.outcome.map_or(0, |o| i64::from(o.reward));
        self.success |= step.outcome.is_some_and(|o| o.success());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::Layout;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn world() -> GridWorld {
        let grid = GridConfig::default();
        GridWorld::new(
            grid,
            &Layout::sample(&grid, &mut ChaCha8Rng::seed_from_u64(3)),
        )
    }

    #[test]
    fn an_idle_human_moves_nothing_and_ends_the_trial_at_the_tick_limit() {
        let mut w = world();
        let limit = manual_tick_limit(w.config());
        assert_eq!(limit, 2 * w.config().max_steps);
        let before = w.clone();
        for tick in 0..limit - 1 {
            let s = manual_step(&mut w, None, tick).unwrap();
            assert_eq!(s.outcome, None);
            assert!(!s.truncated, "tick {tick}");
        }
        assert_eq!(w, before, "idle ticks leave the world as it was");
        assert!(manual_step(&mut w, None, limit - 1).unwrap().truncated);
    }

    #[test]
    fn a_human_action_steps_the_world_and_counts_in_the_metrics() {
        let mut w = world();
        let s = manual_step(&mut w, Some(Action::Front), 0).unwrap();
        assert!(s.outcome.is_some());
        assert_eq!(w.steps(), 1);
        let mut m = EpisodeMetrics::default();
        m.record_manual(&s, Some(Action::Front), 2.0);
        let idle = ManualStep {
            human: None,
            outcome: None,
            truncated: false,
        };
        m.record_manual(&idle, Some(Action::Back), 0.0);
        assert_eq!((m.steps, m.ha_interactions, m.aa_followed), (2, 1, 1));
        assert_eq!(m.return_, 2.0);
    }
}
