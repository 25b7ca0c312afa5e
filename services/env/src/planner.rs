//! The exact planner: the maximum-return action sequence for a layout.
//!
//! Every step's reward splits into a potential difference and a non-negative
//! cost. With `Φ(s) = 40·trees_left + 20·payload + 400` (what cutting, storing
//! and the goal can still pay), a step's reward is `Φ(s) − Φ(s') − cost` where
//! the cost is `2 + 5·payload` for a move and `5·payload` for a cut or a store.
//! Maximising the return is therefore a shortest-path problem with
//! non-negative costs, solved exactly by Dijkstra's algorithm over the states
//! `(end-effector cell, payload, remaining trees)` (DESIGN §2).
//!
//! [`Solution`] enumerates every state reachable from a start, then runs
//! Dijkstra *backwards* from the goal, so it holds the optimal cost-to-go of all
//! of them at once: a plan from the start, and also the optimal action from any
//! state the episode wanders into — which is what the simulated expert human
//! needs when the agent does not follow it. Ties prefer fewer steps, then the
//! lower action index, so plans are deterministic. Blocked actions only cost and
//! never change the state, so the planner never takes one.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::collections::hash_map::Entry;

use rustc_hash::FxHashMap;

use serde::Serialize;

use crate::action::Action;
use crate::config::GridConfig;
use crate::error::PlanError;
use crate::event::Event;
use crate::grid::{GOAL_REWARD, GridWorld, TREE_REWARD};

/// States the planner explores at most before refusing a layout. Sampled
/// default layouts need at most a few hundred thousand.
pub const DEFAULT_STATE_LIMIT: usize = 4_000_000;

/// An optimal action sequence and its return.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Plan {
    /// The grid return of the whole sequence.
    #[serde(rename = "return")]
    pub return_: i64,
    /// The actions, in order; the last one reaches the goal.
    pub actions: Vec<Action>,
}

/// Where one action leads from a state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Edge {
    /// Blocked or trapped: never part of a plan.
    Dead,
    /// Reaches the goal with this cost.
    Goal(u32),
    /// Leads to state `next` with cost `cost`.
    To { next: u32, cost: u32 },
}

/// Cost-to-go, then steps-to-go: ordered lexicographically.
type Value = (u32, u32);
const UNREACHABLE: Value = (u32::MAX, u32::MAX);

/// The optimal cost-to-go of every state reachable from a start.
#[derive(Debug, Clone)]
pub struct Solution {
    config: GridConfig,
    /// The tree cells of the start and their counts then: the mixed radix in
    /// which remaining trees are encoded.
    radix: Vec<(usize, u8)>,
    start: u32,
    start_potential: i64,
    index: FxHashMap<u64, u32>,
    edges: Vec<[Edge; 4]>,
    value: Vec<Value>,
}

impl Solution {
    /// Solves from the world's current state, exploring at most `limit` states.
    ///
    /// # Errors
    /// [`PlanError::EpisodeOver`] if the episode has ended,
    /// [`PlanError::TooLarge`] past `limit` states, [`PlanError::Unsolvable`]
    /// when no sequence reaches the goal.
    pub fn solve(world: &GridWorld, limit: usize) -> Result<Self, PlanError> {
        if world.is_done() {
            return Err(PlanError::EpisodeOver);
        }
        let mut config = *world.config();
        // The planner optimises over an unbounded horizon.
        config.max_steps = u32::MAX;
        let radix: Vec<(usize, u8)> = world
            .trees()
            .iter()
            .enumerate()
            .filter(|&(_, &t)| t > 0)
            .map(|(i, &t)| (i, t))
            .collect();
        let mut configs: u64 = 1;
        for &(_, t) in &radix {
            configs = configs
                .checked_mul(u64::from(t) + 1)
                .ok_or(PlanError::TooLarge { limit })?;
        }
        // Keys must fit in a u64: configs × cells × payloads.
        configs
            .checked_mul(config.cells() as u64 * (u64::from(config.p_max) + 1))
            .ok_or(PlanError::TooLarge { limit })?;

        let mut solution = Self {
            config,
            radix,
            start: 0,
            start_potential: potential_raw(world),
            index: FxHashMap::default(),
            edges: Vec::new(),
            value: Vec::new(),
        };
        solution.explore(world, limit)?;
        solution.backward_dijkstra();
        if solution.value[solution.start as usize] == UNREACHABLE {
            return Err(PlanError::Unsolvable);
        }
        Ok(solution)
    }

    /// The optimal plan from the state this solution was solved from.
    pub fn plan(&self) -> Plan {
        let mut actions = Vec::new();
        let mut state = self.start;
        let mut cost: i64 = 0;
        loop {
            let (action, edge) = self
                .best_edge(state)
                .unwrap_or_else(|| unreachable!("the start reaches the goal"));
            actions.push(action);
            match edge {
                Edge::Goal(c) => {
                    cost += i64::from(c);
                    break;
                }
                Edge::To { next, cost: c } => {
                    cost += i64::from(c);
                    state = next;
                }
                Edge::Dead => unreachable!("best edges are live"),
            }
        }
        Plan {
            return_: self.start_potential - cost,
            actions,
        }
    }

    /// The optimal action from the world's current state, or `None` when that
    /// state is not among those reachable from this solution's start, or the
    /// goal cannot be reached from it.
    pub fn best_action(&self, world: &GridWorld) -> Option<Action> {
        if world.is_done() || world.config().cells() != self.config.cells() {
            return None;
        }
        let key = self.key_of_world(world)?;
        let &state = self.index.get(&key)?;
        self.best_edge(state).map(|(a, _)| a)
    }

    /// Which actions reach the optimal return-to-go from the world's current
    /// state: every action whose cost plus the cost-to-go of its successor is
    /// the least (ties all count, whatever their step counts). `None` when the
    /// state is not among those reachable from this solution's start, or the
    /// goal cannot be reached from it.
    pub fn optimal_actions(&self, world: &GridWorld) -> Option<[bool; 4]> {
        if world.is_done() || world.config().cells() != self.config.cells() {
            return None;
        }
        let key = self.key_of_world(world)?;
        let &state = self.index.get(&key)?;
        let costs = self.edges[state as usize].map(|edge| match edge {
            Edge::Dead => None,
            Edge::Goal(c) => Some(c),
            Edge::To { next, cost } => {
                let (vc, _) = self.value[next as usize];
                // Unreachable successors (u32::MAX) and sums past u32 are
                // no plan.
                vc.checked_add(cost)
            }
        });
        let best = costs.iter().flatten().min()?;
        Some(costs.map(|c| c == Some(*best)))
    }

    /// The optimal return-to-go from the start.
    pub fn optimal_return(&self) -> i64 {
        self.start_potential - i64::from(self.value[self.start as usize].0)
    }

    /// Number of states explored.
    pub fn states(&self) -> usize {
        self.edges.len()
    }

    fn best_edge(&self, state: u32) -> Option<(Action, Edge)> {
        let mut best: Option<(Value, Action, Edge)> = None;
        for (a, &edge) in Action::ALL.iter().zip(&self.edges[state as usize]) {
            let v = match edge {
                Edge::Dead => continue,
                Edge::Goal(c) => (c, 1),
                Edge::To { next, cost } => {
                    let (vc, vs) = self.value[next as usize];
                    if vc == u32::MAX {
                        continue;
                    }
                    (vc + cost, vs + 1)
                }
            };
            if best.is_none_or(|(bv, _, _)| v < bv) {
                best = Some((v, *a, edge));
            }
        }
        best.map(|(_, a, e)| (a, e))
    }

    fn key(&self, trees: &[u8], sector: u16, ring: u16, payload: u8) -> u64 {
        let mut code: u64 = 0;
        for &(cell, max) in self.radix.iter().rev() {
            code = code * (u64::from(max) + 1) + u64::from(trees[cell]);
        }
        let cell = self.config.cell_index(sector, ring) as u64;
        (code * self.config.cells() as u64 + cell) * (u64::from(self.config.p_max) + 1)
            + u64::from(payload)
    }

    fn key_of_world(&self, world: &GridWorld) -> Option<u64> {
        let trees = world.trees();
        // Only states whose trees are a subset of the start's are encodable.
        let mut counted = 0u32;
        for &(cell, max) in &self.radix {
            if trees[cell] > max {
                return None;
            }
            counted += u32::from(trees[cell]);
        }
        if counted != world.trees_left() {
            return None;
        }
        let (s, r) = world.position();
        Some(self.key(trees, s, r, world.payload()))
    }

    fn decode(&self, key: u64, trees: &mut [u8]) -> (u16, u16, u8) {
        let payloads = u64::from(self.config.p_max) + 1;
        let payload = (key % payloads) as u8;
        let rest = key / payloads;
        let cell = (rest % self.config.cells() as u64) as usize;
        let mut code = rest / self.config.cells() as u64;
        trees.fill(0);
        for &(c, max) in &self.radix {
            let base = u64::from(max) + 1;
            trees[c] = (code % base) as u8;
            code /= base;
        }
        let n_r = usize::from(self.config.n_r);
        ((cell / n_r) as u16, (cell % n_r) as u16, payload)
    }

    /// Breadth-first enumeration of the reachable states and their edges.
    fn explore(&mut self, world: &GridWorld, limit: usize) -> Result<(), PlanError> {
        // `base` holds the state being expanded, set once; `scratch` steps
        // from a copy of it, and only actions that are not blocked step.
        let mut base = world.clone();
        let mut scratch = world.clone();
        let (s0, r0) = world.position();
        let mut trees = world.trees().to_vec();
        let start_key = self.key(&trees, s0, r0, world.payload());
        self.index.insert(start_key, 0);
        let mut keys = vec![start_key];
        let mut next = 0usize;
        while next < keys.len() {
            let (s, r, p) = self.decode(keys[next], &mut trees);
            base.set_state(&trees, s, r, p);
            let from = potential_raw(&base);
            let mut edges = [Edge::Dead; 4];
            for (edge, &action) in edges.iter_mut().zip(&Action::ALL) {
                if base.blocked(action).is_some() {
                    continue;
                }
                scratch.clone_from(&base);
                let outcome = scratch
                    .step(action)
                    .unwrap_or_else(|_| unreachable!("scratch episodes are running"));
                *edge = match outcome.event {
                    Event::OutOfBounds | Event::Collision | Event::Trapped => Edge::Dead,
                    Event::Goal => Edge::Goal(cost(from, 0, outcome.reward)),
                    Event::Move | Event::Cut | Event::Store => {
                        let to = potential_raw(&scratch);
                        let (ns, nr) = scratch.position();
                        let next_key = self.key(scratch.trees(), ns, nr, scratch.payload());
                        let id = match self.index.entry(next_key) {
                            Entry::Occupied(e) => *e.get(),
                            Entry::Vacant(e) => {
                                if keys.len() >= limit {
                                    return Err(PlanError::TooLarge { limit });
                                }
                                let id = keys.len() as u32;
                                e.insert(id);
                                keys.push(next_key);
                                id
                            }
                        };
                        Edge::To {
                            next: id,
                            cost: cost(from, to, outcome.reward),
                        }
                    }
                };
            }
            self.edges.push(edges);
            next += 1;
        }
        self.start = 0;
        Ok(())
    }

    /// Dijkstra from the goal over reversed edges: `value[s]` becomes the
    /// least cost (then fewest steps) from `s` to the goal.
    fn backward_dijkstra(&mut self) {
        let n = self.edges.len();
        // Reverse adjacency in compressed rows.
        let mut offsets = vec![0u32; n + 1];
        for edges in &self.edges {
            for edge in edges {
                if let Edge::To { next, .. } = edge {
                    offsets[*next as usize + 1] += 1;
                }
            }
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut preds = vec![(0u32, 0u32); offsets[n] as usize];
        for (from, edges) in self.edges.iter().enumerate() {
            for edge in edges {
                if let &Edge::To { next, cost } = edge {
                    let slot = &mut fill[next as usize];
                    preds[*slot as usize] = (from as u32, cost);
                    *slot += 1;
                }
            }
        }

        self.value = vec![UNREACHABLE; n];
        let mut heap = BinaryHeap::new();
        for (state, edges) in self.edges.iter().enumerate() {
            for edge in edges {
                if let &Edge::Goal(c) = edge {
                    let v = (c, 1);
                    if v < self.value[state] {
                        self.value[state] = v;
                    }
                }
            }
            if self.value[state] != UNREACHABLE {
                heap.push(Reverse((self.value[state], state as u32)));
            }
        }
        while let Some(Reverse((v, state))) = heap.pop() {
            if v > self.value[state as usize] {
                continue;
            }
            let (lo, hi) = (offsets[state as usize], offsets[state as usize + 1]);
            for &(pred, cost) in &preds[lo as usize..hi as usize] {
                let candidate = (v.0 + cost, v.1 + 1);
                if candidate < self.value[pred as usize] {
                    self.value[pred as usize] = candidate;
                    heap.push(Reverse((candidate, pred)));
                }
            }
        }
    }
}

/// `Φ` of DESIGN-derived potential: what cutting, storing and the goal can
/// still pay from this state.
fn potential_of(payload: u8, trees_left: u32) -> i64 {
    2 * i64::from(TREE_REWARD) * i64::from(trees_left)
        + i64::from(TREE_REWARD) * i64::from(payload)
        + i64::from(GOAL_REWARD)
}

/// The planner's potential `Φ(s) = 40·trees_left + 20·payload + 400` of the
/// world's state (0 once the episode has terminated): every step's reward is
/// `Φ(s) − Φ(s') − cost` with a non-negative cost, so `γΦ(s') − Φ(s)` is a
/// potential-based shaping term (Ng, Harada and Russell, 1999) that leaves
/// every optimal policy as it is. Terminal states (goal or trapped) have
/// `Φ = 0`, as the theorem needs; a truncated state keeps its potential.
pub fn potential(world: &GridWorld) -> i64 {
    if world.status() == crate::grid::Status::Terminated {
        return 0;
    }
    potential_raw(world)
}

/// `Φ` of the world's trees and payload, whatever its status.
fn potential_raw(world: &GridWorld) -> i64 {
    potential_of(world.payload(), world.trees_left())
}

/// The non-negative cost of a step: `Φ(s) − Φ(s') − reward`.
fn cost(from: i64, to: i64, reward: i32) -> u32 {
    let c = from - to - i64::from(reward);
    debug_assert!(c >= 0, "step costs are non-negative, got {c}");
    c as u32
}

/// The optimal plan from the world's current state.
///
/// # Errors
/// As [`Solution::solve`] with [`DEFAULT_STATE_LIMIT`].
pub fn plan(world: &GridWorld) -> Result<Plan, PlanError> {
    Solution::solve(world, DEFAULT_STATE_LIMIT).map(|s| s.plan())
}

#[cfg(test)]
mod tests;
