//! π_MA, the lowest level of the paper's hierarchy (§6), which the paper
//! leaves undesigned ("standard robotic tools can be employed"): a kinematic
//! model of a feller-buncher crane, the key point `E_i` of every grid cell,
//! and time-optimal joint trajectories between key points.
//!
//! Nothing here changes a grid rule: the grid world decides what happens,
//! this module says how the crane moves to make it so and how long it takes.

mod crane;
mod site;
mod trajectory;

pub use crane::{CraneConfig, JointLimits, Joints};
pub use site::{MachineConfig, OperationTimes, RegionConfig, Site};
pub use trajectory::{Sample, Trajectory, slew_delta};

/// Why a machine or a grid cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArmError {
    /// A configuration value makes no sense.
    #[error("machine configuration: {0}")]
    Config(String),
    /// A point no pose of the crane reaches.
    #[error("the crane cannot reach a head at radius {radius:.2} m, height {height:.2} m")]
    OutOfReach {
        /// Ground radius, metres.
        radius: f64,
        /// Height, metres.
        height: f64,
    },
    /// A grid whose rings reach beyond the crane.
    #[error(
        "ring {ring}'s key points (radius {radius:.2} m) are out of the crane's reach: it reaches {reachable} ring(s) of this region"
    )]
    Unreachable {
        /// The first ring out of reach.
        ring: u16,
        /// Its key points' ground radius, metres.
        radius: f64,
        /// How many rings the crane reaches (`CfM_arm`).
        reachable: u16,
    },
}
