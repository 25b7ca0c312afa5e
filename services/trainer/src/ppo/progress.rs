//! What training reports after each update.

use serde::Serialize;

use super::loss::LossStats;

/// Training progress after each update.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Progress {
    /// Environment steps so far.
    pub steps: u64,
    /// The step budget.
    pub total_steps: u64,
    /// Wall-clock seconds since training started.
    pub wall_s: f64,
    /// Sample processing rate: steps (rollout and SGD included) per second.
    pub spr: f64,
    /// Episodes finished so far.
    pub episodes: u64,
    /// Mean return of the last 100 episodes.
    pub mean_return: f32,
    /// Success rate of the last 100 episodes.
    pub success_rate: f32,
    /// Mean length of the last 100 episodes.
    pub mean_length: f32,
    /// Mean loss terms over the latest update.
    pub loss: LossStats,
}
