//! The loop guard: episode memory that keeps a greedy agent from repeating
//! itself (DESIGN §3, "How the agent acts").
//!
//! A greedy policy is a function of its observation, and the observation
//! hides tree counts and obstacles. Two things then end episodes unfinished:
//! - **a blocked action repeated**: the end effector stays, the observation
//!   is the same, so the policy asks for the same blocked action until the
//!   step limit;
//! - **circling**: between two cuts or stores the trees and the payload do
//!   not change, so the whole state is the end effector's cell; a policy that
//!   comes back to a cell with the same inputs takes the same way round again.
//!
//! The guard remembers, since the last cut or store (the last change of
//! anything but the cell), which actions were taken from each cell and which
//! of them were blocked. [`LoopGuard::choose`] then takes, of the actions
//! neither out of bounds nor seen blocked from this cell, those tried least
//! often from it, and of those the policy's favourite. On a cell's first
//! visit that is the policy's own choice (unless it is an out-of-bounds or a
//! known-blocked action, which is never optimal); on a return it is the
//! least-used-edge rule of graph exploration, which cannot circle forever:
//! every way out of every cell it keeps coming back to gets taken, so it
//! reaches the next subgoal (a cell it can see) in a bounded number of steps.
//!
//! [`GuardRule`] names the rule a trial or an evaluation uses; `Greedy` is
//! the paper's plain argmax, kept reproducible.

use serde::{Deserialize, Serialize};

use crate::action::Action;
use crate::config::GridConfig;
use crate::error::ConfigError;
use crate::event::Event;

/// How an agent turns its policy's preferences into an action.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GuardRule {
    /// The paper's: the policy's argmax, whatever happened before.
    Greedy,
    /// Never an out-of-bounds action or one seen blocked from this cell
    /// since the last cut or store (both are never optimal); otherwise the
    /// argmax. Changes nothing but repeated blocked actions.
    Blocked,
    /// [`GuardRule::Blocked`], and on a return to a cell since the last cut
    /// or store, the least-tried way out of it (the policy's favourite of
    /// those).
    #[default]
    Guarded,
}

impl GuardRule {
    /// Every rule, for the command line and reports.
    pub const ALL: [GuardRule; 3] = [GuardRule::Greedy, GuardRule::Blocked, GuardRule::Guarded];

    /// The rule's name (`greedy`, `blocked`, `guarded`).
    pub fn name(self) -> &'static str {
        match self {
            GuardRule::Greedy => "greedy",
            GuardRule::Blocked => "blocked",
            GuardRule::Guarded => "guarded",
        }
    }
}

impl std::fmt::Display for GuardRule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for GuardRule {
    type Err = ConfigError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| {
                ConfigError::Json(format!(
                    "unknown agent rule {s:?}: expected guarded, blocked or greedy"
                ))
            })
    }
}

/// What the guard remembers of one episode.
#[derive(Debug, Clone)]
pub struct LoopGuard {
    rule: GuardRule,
    config: GridConfig,
    /// Per cell (sector-major), how often each action was taken from it
    /// since the last cut or store.
    tried: Vec<[u16; 4]>,
    /// Per cell, which actions were seen blocked from it since then.
    blocked: Vec<[bool; 4]>,
}

impl LoopGuard {
    /// A guard for one episode on `config`'s grid.
    pub fn new(rule: GuardRule, config: GridConfig) -> Self {
        let cells = config.cells();
        Self {
            rule,
            config,
            tried: vec![[0; 4]; cells],
            blocked: vec![[false; 4]; cells],
        }
    }

    /// Forgets everything: a new episode (or, inside one, a new state).
    pub fn reset(&mut self) {
        self.tried.fill([0; 4]);
        self.blocked.fill([false; 4]);
    }

    /// Records that `action` was executed from `from` with `event`: a cut or
    /// a store changes the state, so what was learnt before no longer holds.
    pub fn record(&mut self, from: (u16, u16), action: Action, event: Event) {
        match event {
            Event::Cut | Event::Store | Event::Goal | Event::Trapped => self.reset(),
            Event::Move | Event::OutOfBounds | Event::Collision => {
                let cell = self.config.cell_index(from.0, from.1);
                let a = action.index();
                self.tried[cell][a] = self.tried[cell][a].saturating_add(1);
                self.blocked[cell][a] |= event.is_blocked();
            }
        }
    }

    /// The action to take at `position`, given the policy's preference for
    /// each action (higher is preferred: logits or log-probabilities).
    pub fn choose(&self, position: (u16, u16), preference: &[f32; 4]) -> Action {
        let argmax = |allowed: &dyn Fn(usize) -> bool| {
            (0..4)
                .filter(|&i| allowed(i))
                .fold(None, |best: Option<usize>, i| match best {
                    Some(b) if preference[b] >= preference[i] => Some(b),
                    _ => Some(i),
                })
        };
        let plain = argmax(&|_| true).unwrap_or(0);
        if self.rule == GuardRule::Greedy {
            return Action::ALL[plain];
        }
        let cell = self.config.cell_index(position.0, position.1);
        let open = |i: usize| !self.blocked[cell][i] && in_bounds(&self.config, position, i);
        let choice = match self.rule {
            GuardRule::Greedy | GuardRule::Blocked => argmax(&open),
            GuardRule::Guarded => {
                let least = (0..4)
                    .filter(|&i| open(i))
                    .map(|i| self.tried[cell][i])
                    .min();
                least.and_then(|least| argmax(&|i| open(i) && self.tried[cell][i] == least))
            }
        };
        Action::ALL[choice.unwrap_or(plain)]
    }
}

/// Whether action `i` from `position` stays on the grid.
fn in_bounds(config: &GridConfig, (sector, ring): (u16, u16), i: usize) -> bool {
    match Action::ALL[i] {
        Action::Left => config.wrap || sector + 1 < config.n_c,
        Action::Right => config.wrap || sector > 0,
        Action::Front => ring + 1 < config.n_r,
        Action::Back => ring > 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridWorld;
    use crate::layout::Layout;

    fn prefer(a: Action) -> [f32; 4] {
        let mut p = [0.0; 4];
        p[a.index()] = 1.0;
        p
    }

    #[test]
    fn a_first_visit_takes_the_policys_favourite() {
        let guard = LoopGuard::new(GuardRule::Guarded, GridConfig::default());
        for a in [Action::Left, Action::Right, Action::Front] {
            assert_eq!(guard.choose((0, 0), &prefer(a)), a);
        }
    }

    #[test]
    fn never_out_of_bounds_unless_greedy() {
        let guard = LoopGuard::new(GuardRule::Blocked, GridConfig::default());
        let mut p = prefer(Action::Back);
        p[Action::Left.index()] = 0.5;
        assert_eq!(guard.choose((0, 0), &p), Action::Left);
        let greedy = LoopGuard::new(GuardRule::Greedy, GridConfig::default());
        assert_eq!(greedy.choose((0, 0), &p), Action::Back);
    }

    #[test]
    fn a_blocked_action_is_not_repeated_until_the_state_changes() {
        // Trees in ring 0 of sector 1 shadow ring 1 behind them.
        let config = GridConfig::default();
        let mut trees = vec![vec![0i64; 3]; 8];
        trees[1][0] = 2;
        let mut world = GridWorld::new(config, &Layout::from_nested(&config, &trees).unwrap());
        world.step(Action::Front).unwrap();
        let mut guard = LoopGuard::new(GuardRule::Blocked, config);
        let from = world.position();
        let mut p = prefer(Action::Left);
        p[Action::Front.index()] = 0.5;
        let outcome = world.step(Action::Left).unwrap();
        assert_eq!(outcome.event, Event::Collision);
        guard.record(from, Action::Left, outcome.event);
        assert_eq!(guard.choose(from, &p), Action::Front);
        // A cut elsewhere forgets it.
        guard.record((3, 0), Action::Back, Event::Cut);
        assert_eq!(guard.choose(from, &p), Action::Left);
    }

    #[test]
    fn a_return_takes_the_least_tried_way_out() {
        let mut guard = LoopGuard::new(GuardRule::Guarded, GridConfig::default());
        let mut p = prefer(Action::Left);
        p[Action::Front.index()] = 0.5;
        p[Action::Right.index()] = 0.2;
        let cell = (2, 1);
        guard.record(cell, Action::Left, Event::Move);
        assert_eq!(guard.choose(cell, &p), Action::Front);
        guard.record(cell, Action::Front, Event::Move);
        assert_eq!(guard.choose(cell, &p), Action::Right);
        guard.record(cell, Action::Right, Event::Move);
        guard.record(cell, Action::Back, Event::Move);
        assert_eq!(
            guard.choose(cell, &p),
            Action::Left,
            "all tried once: the favourite"
        );
        // The plain "blocked" rule circles as the policy does.
        let mut blocked = LoopGuard::new(GuardRule::Blocked, GridConfig::default());
        blocked.record(cell, Action::Left, Event::Move);
        assert_eq!(blocked.choose(cell, &p), Action::Left);
    }

    #[test]
    fn a_policy_that_circles_reaches_a_subgoal_under_the_guard() {
        // A policy that always goes left (counter-clockwise) at ring 0 and
        // back at ring 1 never reaches the tree at (4, 2) on its own.
        let config = GridConfig::default();
        let mut trees = vec![vec![0i64; 3]; 8];
        trees[4][2] = 1;
        let mut world = GridWorld::new(config, &Layout::from_nested(&config, &trees).unwrap());
        let mut guard = LoopGuard::new(GuardRule::Guarded, config);
        let policy = |world: &GridWorld| {
            prefer(if world.position().1 == 0 {
                Action::Left
            } else {
                Action::Back
            })
        };
        let mut cut = false;
        while !world.is_done() && !cut {
            let from = world.position();
            let a = guard.choose(from, &policy(&world));
            let outcome = world.step(a).unwrap();
            guard.record(from, a, outcome.event);
            cut = outcome.event == Event::Cut;
        }
        assert!(
            cut,
            "the guarded walk reached the tree within {} steps",
            world.steps()
        );
        let mut plain = GridWorld::new(config, &Layout::from_nested(&config, &trees).unwrap());
        let greedy = LoopGuard::new(GuardRule::Greedy, config);
        while !plain.is_done() {
            let a = greedy.choose(plain.position(), &policy(&plain));
            assert_ne!(plain.step(a).unwrap().event, Event::Cut);
        }
    }
}
