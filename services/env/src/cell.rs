//! What a cell is to someone looking at the grid: the classes the web page
//! and the Python package's renderers colour, from the step rules' own
//! predicates, so no drawing code holds a game rule.

use serde::Serialize;

use crate::grid::GridWorld;

/// What one cell looks like.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CellKind {
    /// No trees.
    Empty,
    /// The storage key point (a subgoal while the head carries trees).
    Storage,
    /// Trees the end effector can cut now.
    Subgoal,
    /// Trees behind trees nearer the base: the arm cannot reach them.
    Shadowed,
    /// Reachable trees, but the head is full: an obstacle until it unloads.
    Full,
}

impl CellKind {
    /// Every kind, in the order of their codes ([`CellKind::code`]).
    pub const ALL: [CellKind; 5] = [
        CellKind::Empty,
        CellKind::Storage,
        CellKind::Subgoal,
        CellKind::Shadowed,
        CellKind::Full,
    ];

    /// A small integer per kind (its place in [`CellKind::ALL`]), for
    /// arrays of cells.
    pub fn code(self) -> u8 {
        self as u8
    }
}

impl GridWorld {
    /// What cell `(sector, ring)` is now.
    pub fn cell_kind(&self, sector: u16, ring: u16) -> CellKind {
        if (sector, ring) == (0, 0) {
            CellKind::Storage
        } else if self.trees_at(sector, ring) == 0 {
            CellKind::Empty
        } else if self.arm_blocked(sector, ring) {
            CellKind::Shadowed
        } else if self.is_subgoal(sector, ring) {
            CellKind::Subgoal
        } else {
            CellKind::Full
        }
    }
}
