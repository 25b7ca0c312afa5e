//! Errors of the environment crate, one enum per kind of bad input, so callers
//! (the CLI, later the gRPC services) can map each to the right exit code or
//! status without parsing strings.

use thiserror::Error;

/// A grid configuration that makes no sense.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ConfigError {
    /// The JSON text did not parse, or named an unknown field.
    #[error("invalid configuration JSON: {0}")]
    Json(String),
    /// `n_c < 2`: one sector cannot form a radial grid.
    #[error("n_c must be at least 2, got {0}")]
    TooFewSectors(u16),
    /// `n_r < 1`.
    #[error("n_r must be at least 1, got {0}")]
    TooFewRings(u16),
    /// `p_max` outside `1..=MAX_PAYLOAD`.
    #[error("p_max must be between 1 and {max}, got {0}", max = crate::config::MAX_PAYLOAD)]
    Capacity(u8),
    /// `max_steps` outside `1..=MAX_EPISODE_STEPS`.
    #[error("max_steps must be between 1 and {max}, got {0}", max = crate::config::MAX_EPISODE_STEPS)]
    MaxSteps(u32),
    /// More cells than the planner and features are built for.
    #[error("the grid has {cells} cells, more than the {max} Tandem can plan", max = crate::config::MAX_CELLS)]
    TooLarge {
        /// `n_c * n_r` of the refused configuration.
        cells: usize,
    },
}

/// A layout that does not fit its configuration.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum LayoutError {
    /// The JSON text did not parse.
    #[error("invalid layout JSON: {0}")]
    Json(String),
    /// The outer array must have one entry per sector.
    #[error("layout has {got} sectors, the configuration has n_c = {want}")]
    Sectors {
        /// Sectors in the layout.
        got: usize,
        /// `n_c` of the configuration.
        want: u16,
    },
    /// Each sector must list one count per ring.
    #[error("sector {sector} has {got} rings, the configuration has n_r = {want}")]
    Rings {
        /// The offending sector.
        sector: usize,
        /// Rings given for it.
        got: usize,
        /// `n_r` of the configuration.
        want: u16,
    },
    /// A tree count below zero.
    #[error("cell (sector {sector}, ring {ring}) has a negative tree count {count}")]
    Negative {
        /// Sector of the cell.
        sector: usize,
        /// Ring of the cell.
        ring: usize,
        /// The count given.
        count: i64,
    },
    /// A tree count too large to store.
    #[error("cell (sector {sector}, ring {ring}) has {count} trees, at most 255 are allowed")]
    TooMany {
        /// Sector of the cell.
        sector: usize,
        /// Ring of the cell.
        ring: usize,
        /// The count given.
        count: i64,
    },
    /// The storage key point never holds trees.
    #[error("the storage cell (sector 0, ring 0) cannot hold trees, it has {0}")]
    TreesOnStorage(u8),
    /// A layout without trees has no goal to reach.
    #[error("the layout has no trees, so there is nothing to harvest")]
    Empty,
}

/// A step that cannot be taken.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum StepError {
    /// Actions are 0 (left), 1 (right), 2 (front), 3 (back).
    #[error("action {0} is out of range: actions are 0 left, 1 right, 2 front, 3 back")]
    InvalidAction(i64),
    /// The episode already terminated or was truncated.
    #[error("the episode is over (it ended after step {steps}); reset before stepping again")]
    EpisodeOver {
        /// Steps the finished episode took.
        steps: u32,
    },
}

/// Why the exact planner has no plan.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum PlanError {
    /// The reachable state space exceeds the planner's budget.
    #[error("the layout has too many reachable states to plan exactly (more than {limit})")]
    TooLarge {
        /// The state budget that was exceeded.
        limit: usize,
    },
    /// No action sequence reaches the goal from this state.
    #[error("no action sequence reaches the goal from this state")]
    Unsolvable,
    /// The episode is already over.
    #[error("the episode is already over")]
    EpisodeOver,
}
