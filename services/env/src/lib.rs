//! The `adaptive_grid` world and the `assist` shared-autonomy MDP of the paper
//! (DESIGN §2–§4): configuration, layouts, step rules, observations and
//! features, the exact planner, simulated humans, a vectorised form for
//! training, and the hierarchy around the grid (DESIGN §2a): π_E's options
//! and clusters, and π_MA's crane ([`arm`]).
//!
//! This crate does no I/O; every service and the CLI build on it.

mod action;
pub mod arm;
mod assist;
mod cell;
mod config;
mod error;
mod event;
mod grid;
mod guard;
pub mod human;
mod layout;
mod manual;
mod metrics;
mod observation;
mod options;
mod planner;
mod vec_env;

pub use action::{
    Action, HumanAction, angle_error, cosine, human_action_from_index, human_action_index,
};
pub use assist::{
    AssistConfig, AssistStep, DEFAULT_OVERRIDE_P, HUMAN_ONEHOT_LEN, R1Scale, Z1_LEN,
    agreement_reward, assist_feature_len, assist_step, write_assist_features,
};
pub use cell::CellKind;
pub use config::{GridConfig, MAX_CELLS, MAX_EPISODE_STEPS, MAX_PAYLOAD};
pub use error::{ConfigError, LayoutError, PlanError, StepError};
pub use event::{Event, StepOutcome};
pub use grid::{
    BLOCKED_PENALTY, Blocked, CARRY_COST, GOAL_REWARD, GridWorld, MOVE_REWARD, Status,
    TRAPPED_PENALTY, TREE_REWARD,
};
pub use guard::{GuardRule, LoopGuard};
pub use layout::{Layout, sample_into};
pub use manual::{ManualStep, manual_step, manual_tick_limit};
pub use metrics::EpisodeMetrics;
pub use observation::{Observation, write_features, write_s3};
pub use options::{
    Cluster, ClusterCell, Operation, OptionPlan, OptionStep, describe, option_episode, option_plan,
    step_options,
};
pub use planner::{DEFAULT_STATE_LIMIT, Plan, Solution, plan, potential};
pub use vec_env::{StepBuffers, VecEnv};
