//! What a step did, and how it ended the episode if it did.

use serde::{Deserialize, Serialize};

/// The event of one step (DESIGN §2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Event {
    /// Moved to a free cell.
    Move,
    /// Moved onto a subgoal tree cell and cut trees.
    Cut,
    /// Moved onto the storage cell and stored the payload.
    Store,
    /// Stored the last trees: the episode terminates with success.
    Goal,
    /// The target was outside the grid; the end effector stayed.
    OutOfBounds,
    /// The target was an obstacle or shadowed by trees under the arm; the end
    /// effector stayed.
    Collision,
    /// After the step every action is blocked: the episode terminates with
    /// failure. The step's own move, cut or store still happened and its reward
    /// is included; this event replaces its name.
    Trapped,
}

impl Event {
    /// The wire name (`"move"`, `"cut"`, …).
    pub fn name(self) -> &'static str {
        match self {
            Event::Move => "move",
            Event::Cut => "cut",
            Event::Store => "store",
            Event::Goal => "goal",
            Event::OutOfBounds => "out_of_bounds",
            Event::Collision => "collision",
            Event::Trapped => "trapped",
        }
    }

    /// Whether the end effector stayed where it was.
    pub fn is_blocked(self) -> bool {
        matches!(self, Event::OutOfBounds | Event::Collision)
    }
}

/// The result of one grid-world step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepOutcome {
    /// The grid reward `R1` of the step.
    pub reward: i32,
    /// What happened.
    pub event: Event,
    /// Trees cut (event `cut`) or stored (`store`/`goal`) by this step.
    pub moved_trees: u8,
    /// The episode ended by reaching the goal or getting trapped.
    pub terminated: bool,
    /// The episode ran out of steps.
    pub truncated: bool,
}

impl StepOutcome {
    /// Whether the episode is over after this step.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }

    /// Whether the episode ended in success.
    pub fn success(&self) -> bool {
        self.event == Event::Goal
    }
}
