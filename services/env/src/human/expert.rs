//! The expert: the exact planner's optimal action.

use rand::Rng;

use crate::action::HumanAction;
use crate::grid::GridWorld;
use crate::human::Human;
use crate::planner::{DEFAULT_STATE_LIMIT, Solution};

/// Proposes the exact planner's optimal action from the current state.
///
/// The planner is solved once per layout, from the episode's start, which
/// covers every state the episode can reach; so the expert stays optimal after
/// the agent (or noise) takes it off its own plan. When no plan exists (a
/// layout too large to plan, or no way to the goal) it proposes no action.
#[derive(Debug, Default)]
pub struct Expert {
    cache: Option<(Vec<u8>, Solution)>,
}

impl Expert {
    /// A new expert with an empty plan cache.
    pub fn new() -> Self {
        Self::default()
    }
}

impl Human for Expert {
    fn act(&mut self, world: &GridWorld, _rng: &mut dyn Rng) -> HumanAction {
        let stale = self
            .cache
            .as_ref()
            .is_none_or(|(layout, _)| layout != world.initial_trees());
        if stale {
            let mut start = world.clone();
            start.reset_from(world.initial_trees());
            self.cache = Solution::solve(&start, DEFAULT_STATE_LIMIT)
                .ok()
                .map(|s| (world.initial_trees().to_vec(), s));
        }
        self.cache.as_ref()?.1.best_action(world)
    }
}
