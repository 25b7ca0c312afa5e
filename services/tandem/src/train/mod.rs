//! `tandem train …` and `tandem eval`: the paper's learning stages.

mod eval;
mod pretrain;
mod progress;

use anyhow::Result;
use clap::Subcommand;

pub use eval::{EvalArgs, run as run_eval};

/// The `train` command group.
#[derive(Debug, Subcommand)]
pub enum TrainCommand {
    /// Stage I: PPO on the grid world; the surrogate optimal policy.
    Pretrain(pretrain::PretrainArgs),
}

/// Runs a `train` command.
pub fn run(cmd: TrainCommand) -> Result<()> {
    match cmd {
        TrainCommand::Pretrain(args) => pretrain::run(&args),
    }
}
