//! The composable wrappers `idle(p)` and `noisy(p)`.

use rand::{Rng, RngExt};

use crate::action::{Action, HumanAction};
use crate::grid::GridWorld;
use crate::human::Human;

/// `idle(p, inner)`: no action with probability `p`, else `inner`'s proposal.
/// The inner human is asked every step, so its own state (and random stream)
/// does not depend on when it idles.
pub struct Idle<H> {
    p: f64,
    inner: H,
}

impl<H: Human> Idle<H> {
    /// Wraps `inner`; `p` is clamped to `[0, 1]`.
    pub fn new(p: f64, inner: H) -> Self {
        Self {
            p: p.clamp(0.0, 1.0),
            inner,
        }
    }
}

impl<H: Human> Human for Idle<H> {
    fn act(&mut self, world: &GridWorld, rng: &mut dyn Rng) -> HumanAction {
        let proposal = self.inner.act(world, rng);
        if rng.random_bool(self.p) {
            None
        } else {
            proposal
        }
    }
}

/// `noisy(p, inner)`: with probability `p` the paper's Appendix B perturbation
/// `a = (a + U{0..3}) mod 4` (which leaves `a` unchanged a quarter of the time).
/// No action stays no action.
pub struct Noisy<H> {
    p: f64,
    inner: H,
}

impl<H: Human> Noisy<H> {
    /// Wraps `inner`; `p` is clamped to `[0, 1]`.
    pub fn new(p: f64, inner: H) -> Self {
        Self {
            p: p.clamp(0.0, 1.0),
            inner,
        }
    }
}

/// The paper's Appendix B: `a + randint(0, 4)`, wrapped into `0..=3`.
pub(crate) fn perturb(a: Action, rng: &mut dyn Rng) -> Action {
    Action::ALL[(a.index() + rng.random_range(0..4)) % 4]
}

impl<H: Human> Human for Noisy<H> {
    fn act(&mut self, world: &GridWorld, rng: &mut dyn Rng) -> HumanAction {
        let a = self.inner.act(world, rng)?;
        Some(if rng.random_bool(self.p) {
            perturb(a, rng)
        } else {
            a
        })
    }
}
