//! The random human: a uniformly random action.

use rand::{Rng, RngExt};

use crate::action::{Action, HumanAction};
use crate::grid::GridWorld;
use crate::human::Human;

/// Proposes one of the four actions uniformly at random.
#[derive(Debug, Clone, Copy, Default)]
pub struct RandomHuman;

impl Human for RandomHuman {
    fn act(&mut self, _world: &GridWorld, rng: &mut dyn Rng) -> HumanAction {
        Some(Action::ALL[rng.random_range(0..4)])
    }
}
