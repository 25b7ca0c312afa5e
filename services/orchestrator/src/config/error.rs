//! Why a trial specification is refused: each a client's mistake, said in
//! words (INVALID_ARGUMENT on the wire, `crate::status`).

use std::time::Duration;

use tandem_serving::limits::LimitError;
use tandem_wire::WireError;

/// A trial specification that makes no sense.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    /// The grid configuration.
    #[error(transparent)]
    Grid(#[from] WireError),
    /// A name, list or label past its limit.
    #[error(transparent)]
    Limit(#[from] LimitError),
    /// The explicit layout.
    #[error("layout: {0}")]
    Layout(String),
    /// A human preset that does not exist.
    #[error("human.preset {0} is not a preset (1 expert, 2 least-noisy, 3 medium, 4 random)")]
    Preset(i32),
    /// A replay human without trials to replay.
    #[error("human.replay needs at least one recorded trial id")]
    NoReplayTrials,
    /// An agent rule that does not exist.
    #[error("agent.rule {0} is not a rule (1 guarded, 2 blocked, 3 greedy)")]
    Rule(i32),
    /// Neither a human nor an agent.
    #[error("a trial needs a human, an agent, or both")]
    NoActor,
    /// The autonomy settings.
    #[error("assist: {0}")]
    Assist(String),
    /// A negative human timeout.
    #[error("human_timeout is negative")]
    NegativeTimeout,
    /// A human timeout past the longest.
    #[error("human_timeout {asked:?} is longer than {max:?}")]
    LongTimeout {
        /// The timeout asked for.
        asked: Duration,
        /// The longest.
        max: Duration,
    },
    /// The machine on the grid.
    #[error("machine: {0}")]
    Machine(String),
    /// A time scale outside its range.
    #[error("time_scale {asked} is not between 0 and {max}")]
    TimeScale {
        /// The scale asked for.
        asked: f64,
        /// The largest.
        max: f64,
    },
    /// A fallback that does not exist.
    #[error("fallback {0} is not a fallback (1 human, 2 hold, 3 planner)")]
    Fallback(i32),
    /// More labels than a trial may have.
    #[error("{count} labels, more than the {max} a trial may have")]
    Labels {
        /// How many it has.
        count: usize,
        /// The most.
        max: usize,
    },
}
