//! The `adaptive_grid` world: state and step rules of DESIGN §2.
//!
//! The hot path (one step, the blocked test, the features) touches a handful of
//! bytes: per sector the innermost ring holding trees is cached, because
//! "arm-blocked" and "accessible" both reduce to comparing a ring with it. That
//! is what lets the vectorised environment step tens of millions of times a
//! second.

use crate::action::Action;
use crate::config::GridConfig;
use crate::error::StepError;
use crate::event::{Event, StepOutcome};
use crate::layout::Layout;

/// Reward of any move that is not a cut or a store.
pub const MOVE_REWARD: i32 = -2;
/// Extra penalty of a blocked action (collision or out of bounds).
pub const BLOCKED_PENALTY: i32 = -20;
/// Reward per tree cut, and per tree stored.
pub const TREE_REWARD: i32 = 20;
/// Carrying cost per tree in the payload before the step.
pub const CARRY_COST: i32 = -5;
/// Bonus when the last trees are stored.
pub const GOAL_REWARD: i32 = 400;
/// Penalty when every action is blocked.
pub const TRAPPED_PENALTY: i32 = -400;

/// Why an action is blocked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Blocked {
    /// The target lies outside the grid.
    OutOfBounds,
    /// The target is an obstacle, or trees under the arm shadow it.
    Collision,
}

/// How an episode stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Still running.
    Running,
    /// Ended by the goal (success) or by being trapped (failure).
    Terminated,
    /// Ran out of steps (failure).
    Truncated,
}

/// One grid world: the configuration, the trees left, and the end effector.
#[derive(Debug, PartialEq, Eq)]
pub struct GridWorld {
    config: GridConfig,
    /// Trees per cell now, sector-major.
    trees: Vec<u8>,
    /// Trees per cell at the start of the episode, for planners and humans that
    /// key their caches by layout.
    initial: Vec<u8>,
    /// Per sector, the innermost ring holding trees, or `n_r` if none.
    first_tree_ring: Vec<u16>,
    /// Trees left anywhere; the goal needs it at zero.
    trees_left: u32,
    sector: u16,
    ring: u16,
    payload: u8,
    steps: u32,
    status: Status,
}

/// By hand rather than derived, for `clone_from`: restoring a world from a
/// saved one reuses its buffers, which the planner does for every edge it
/// explores.
impl Clone for GridWorld {
    fn clone(&self) -> Self {
        Self {
            config: self.config,
            trees: self.trees.clone(),
            initial: self.initial.clone(),
            first_tree_ring: self.first_tree_ring.clone(),
            trees_left: self.trees_left,
            sector: self.sector,
            ring: self.ring,
            payload: self.payload,
            steps: self.steps,
            status: self.status,
        }
    }

    fn clone_from(&mut self, source: &Self) {
        // Destructured, so a new field cannot be forgotten here.
        let Self {
            config,
            trees,
            initial,
            first_tree_ring,
            trees_left,
            sector,
            ring,
            payload,
            steps,
            status,
        } = source;
        self.config = *config;
        self.trees.clone_from(trees);
        self.initial.clone_from(initial);
        self.first_tree_ring.clone_from(first_tree_ring);
        self.trees_left = *trees_left;
        self.sector = *sector;
        self.ring = *ring;
        self.payload = *payload;
        self.steps = *steps;
        self.status = *status;
    }
}

impl GridWorld {
    /// A world at the start of an episode on `layout`.
    pub fn new(config: GridConfig, layout: &Layout) -> Self {
        let cells = config.cells();
        let mut world = Self {
            config,
            trees: vec![0; cells],
            initial: vec![0; cells],
            first_tree_ring: vec![config.n_r; usize::from(config.n_c)],
            trees_left: 0,
            sector: 0,
            ring: 0,
            payload: 0,
            steps: 0,
            status: Status::Running,
        };
        world.reset_from(layout.trees());
        world
    }

    /// Starts a new episode on flat tree counts, reusing the buffers (no
    /// allocation). The counts must be a valid layout for this configuration.
    pub fn reset_from(&mut self, trees: &[u8]) {
        self.trees.copy_from_slice(trees);
        self.initial.copy_from_slice(trees);
        self.sector = 0;
        self.ring = 0;
        self.payload = 0;
        self.steps = 0;
        self.status = Status::Running;
        self.recount();
    }

    /// Puts the world into an arbitrary state (for the planner's search, and
    /// for mirrors of a remote trial such as the gateway's): `trees` now,
    /// the end effector at `(sector, ring)` carrying `payload`. The step
    /// counter restarts at 0 and the episode is running. The counts must fit
    /// this configuration and the position must be on the grid.
    pub fn set_state(&mut self, trees: &[u8], sector: u16, ring: u16, payload: u8) {
        self.trees.copy_from_slice(trees);
        self.sector = sector;
        self.ring = ring;
        self.payload = payload;
        self.steps = 0;
        self.status = Status::Running;
        self.recount();
    }

    fn recount(&mut self) {
        let n_r = usize::from(self.config.n_r);
        self.trees_left = 0;
        for (s, first) in self.first_tree_ring.iter_mut().enumerate() {
            let rings = &self.trees[s * n_r..(s + 1) * n_r];
            *first = rings
                .iter()
                .position(|&t| t > 0)
                .map_or(self.config.n_r, |r| r as u16);
            self.trees_left += rings.iter().map(|&t| u32::from(t)).sum::<u32>();
        }
    }

    /// The configuration.
    pub fn config(&self) -> &GridConfig {
        &self.config
    }

    /// Trees per cell now, flat sector-major.
    pub fn trees(&self) -> &[u8] {
        &self.trees
    }

    /// Trees per cell at the start of the episode.
    pub fn initial_trees(&self) -> &[u8] {
        &self.initial
    }

    /// Trees now, nested `trees[sector][ring]`.
    pub fn trees_nested(&self) -> Vec<Vec<u8>> {
        crate::layout::nest(&self.trees, self.config.n_r)
    }

    /// Trees left anywhere.
    pub fn trees_left(&self) -> u32 {
        self.trees_left
    }

    /// The end effector's cell, `(sector, ring)`.
    pub fn position(&self) -> (u16, u16) {
        (self.sector, self.ring)
    }

    /// Trees in the end effector.
    pub fn payload(&self) -> u8 {
        self.payload
    }

    /// Steps taken this episode.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// How the episode stands.
    pub fn status(&self) -> Status {
        self.status
    }

    /// Whether the episode is over.
    pub fn is_done(&self) -> bool {
        self.status != Status::Running
    }

    /// Tree count of cell `(sector, ring)`.
    pub fn trees_at(&self, sector: u16, ring: u16) -> u8 {
        self.trees[self.config.cell_index(sector, ring)]
    }

    /// The innermost ring of `sector` holding trees, or `n_r` if none.
    pub(crate) fn first_tree_ring(&self, sector: u16) -> u16 {
        self.first_tree_ring[usize::from(sector)]
    }

    /// `arm_blocked(s, r)`: trees lie in a ring inside `r` of sector `s`.
    pub fn arm_blocked(&self, sector: u16, ring: u16) -> bool {
        ring > self.first_tree_ring[usize::from(sector)]
    }

    /// `accessible(c)`: the cell holds trees and the arm reaches it.
    pub fn accessible(&self, sector: u16, ring: u16) -> bool {
        // The innermost tree ring of a sector is the only accessible tree cell.
        ring == self.first_tree_ring[usize::from(sector)]
    }

    /// Whether a cell is an (augmented) subgoal: storage while carrying, or an
    /// accessible tree cell while the end effector has room.
    pub fn is_subgoal(&self, sector: u16, ring: u16) -> bool {
        if sector == 0 && ring == 0 {
            self.payload > 0
        } else {
            self.accessible(sector, ring) && self.payload < self.config.p_max
        }
    }

    /// `obstacle(c)`: the cell holds trees and is not a subgoal.
    pub fn is_obstacle(&self, sector: u16, ring: u16) -> bool {
        self.trees_at(sector, ring) > 0 && !self.is_subgoal(sector, ring)
    }

    /// The cell an action leads to, or `None` when it is out of bounds.
    pub fn target(&self, action: Action) -> Option<(u16, u16)> {
        let n_c = self.config.n_c;
        match action {
            Action::Left => {
                if self.sector + 1 < n_c {
                    Some((self.sector + 1, self.ring))
                } else {
                    self.config.wrap.then_some((0, self.ring))
                }
            }
            Action::Right => {
                if self.sector > 0 {
                    Some((self.sector - 1, self.ring))
                } else {
                    self.config.wrap.then_some((n_c - 1, self.ring))
                }
            }
            Action::Front => {
                (self.ring + 1 < self.config.n_r).then_some((self.sector, self.ring + 1))
            }
            Action::Back => (self.ring > 0).then(|| (self.sector, self.ring - 1)),
        }
    }

    /// Whether `action` is blocked now, and why.
    pub fn blocked(&self, action: Action) -> Option<Blocked> {
        match self.target(action) {
            None => Some(Blocked::OutOfBounds),
            Some((s, r)) => self.target_blocked(s, r).then_some(Blocked::Collision),
        }
    }

    /// A target cell is blocked when the arm would pass through trees or the
    /// cell is an obstacle (trees while the end effector is full).
    fn target_blocked(&self, sector: u16, ring: u16) -> bool {
        let first = self.first_tree_ring[usize::from(sector)];
        ring > first || (ring == first && self.payload >= self.config.p_max)
    }

    /// Whether every action is blocked.
    pub fn trapped(&self) -> bool {
        Action::ALL.iter().all(|&a| self.blocked(a).is_some())
    }

    /// Takes one step.
    ///
    /// # Errors
    /// [`StepError::EpisodeOver`] once the episode has terminated or been
    /// truncated.
    pub fn step(&mut self, action: Action) -> Result<StepOutcome, StepError> {
        if self.status != Status::Running {
            return Err(StepError::EpisodeOver { steps: self.steps });
        }
        let carry = CARRY_COST * i32::from(self.payload);
        let mut outcome = StepOutcome {
            reward: 0,
            event: Event::Move,
            moved_trees: 0,
            terminated: false,
            truncated: false,
        };
        match self.target(action) {
            None => {
                outcome.reward = MOVE_REWARD + BLOCKED_PENALTY + carry;
                outcome.event = Event::OutOfBounds;
            }
            Some((s, r)) if self.target_blocked(s, r) => {
                outcome.reward = MOVE_REWARD + BLOCKED_PENALTY + carry;
                outcome.event = Event::Collision;
            }
            Some((s, r)) => {
                self.sector = s;
                self.ring = r;
                let cell = self.config.cell_index(s, r);
                let here = self.trees[cell];
                if here > 0 {
                    let n = here.min(self.config.p_max - self.payload);
                    self.trees[cell] -= n;
                    self.payload += n;
                    self.trees_left -= u32::from(n);
                    if self.trees[cell] == 0 {
                        self.advance_first_tree_ring(s);
                    }
                    outcome.reward = TREE_REWARD * i32::from(n) + carry;
                    outcome.event = Event::Cut;
                    outcome.moved_trees = n;
                } else if cell == 0 && self.payload > 0 {
                    let n = self.payload;
                    self.payload = 0;
                    outcome.reward = TREE_REWARD * i32::from(n) + carry;
                    outcome.event = Event::Store;
                    outcome.moved_trees = n;
                    if self.trees_left == 0 {
                        outcome.reward += GOAL_REWARD;
                        outcome.event = Event::Goal;
                        outcome.terminated = true;
                    }
                } else {
                    outcome.reward = MOVE_REWARD + carry;
                }
            }
        }
        self.steps += 1;
        if !outcome.terminated && self.trapped() {
            outcome.reward += TRAPPED_PENALTY;
            outcome.event = Event::Trapped;
            outcome.terminated = true;
        }
        if !outcome.terminated && self.steps >= self.config.max_steps {
            outcome.truncated = true;
        }
        self.status = if outcome.terminated {
            Status::Terminated
        } else if outcome.truncated {
            Status::Truncated
        } else {
            Status::Running
        };
        Ok(outcome)
    }

    /// After sector `s`'s innermost tree cell emptied, find the next one out.
    fn advance_first_tree_ring(&mut self, sector: u16) {
        let n_r = self.config.n_r;
        let base = usize::from(sector) * usize::from(n_r);
        let mut r = self.first_tree_ring[usize::from(sector)];
        while r < n_r && self.trees[base + usize::from(r)] == 0 {
            r += 1;
        }
        self.first_tree_ring[usize::from(sector)] = r;
    }
}
