//! Simulated humans (DESIGN §4), for training, tests and load.
//!
//! A human is anything that, shown the world, proposes an action or none. The
//! base humans ([`Expert`], [`PolicyHuman`], [`Replay`], [`RandomHuman`]) are
//! composed with the wrappers [`Idle`] and [`Noisy`]; [`Preset`] names the four
//! combinations the paper uses.

mod expert;
mod policy;
mod preset;
mod random;
mod replay;
mod wrappers;

use rand::Rng;

use crate::action::HumanAction;
use crate::grid::GridWorld;

pub use expert::Expert;
pub use policy::{GreedyPolicy, PolicyHuman};
pub use preset::Preset;
pub use random::RandomHuman;
pub use replay::Replay;
pub use wrappers::{Idle, Noisy};

/// A (simulated) human actor.
pub trait Human: Send {
    /// The human's proposal in the world's current state.
    fn act(&mut self, world: &GridWorld, rng: &mut dyn Rng) -> HumanAction;
}

impl<H: Human + ?Sized> Human for Box<H> {
    fn act(&mut self, world: &GridWorld, rng: &mut dyn Rng) -> HumanAction {
        (**self).act(world, rng)
    }
}
