//! `tandem train …` and `tandem eval`: the paper's learning stages.

mod cvae;
mod eval;
mod pretrain;
mod progress;
mod record;
mod shared;

use anyhow::Result;
use clap::Subcommand;

pub use eval::{EvalArgs, run as run_eval};

/// The `train` command group.
#[derive(Debug, Subcommand)]
pub enum TrainCommand {
    /// Stage I: PPO on the grid world; the surrogate optimal policy.
    Pretrain(pretrain::PretrainArgs),
    /// Record simulated manual trials (Stage II data) as JSON lines.
    Record(record::RecordArgs),
    /// Stage II: the cVAE encoding the human's z1 from recorded trials.
    Cvae(cvae::CvaeArgs),
    /// Stage III: PPO on the shared-autonomy MDP with a simulated human; ends
    /// with the Stage IV table.
    Shared(shared::SharedArgs),
}

/// Runs a `train` command.
pub fn run(cmd: TrainCommand) -> Result<()> {
    match cmd {
        TrainCommand::Pretrain(args) => pretrain::run(&args),
        TrainCommand::Record(args) => record::run(&args),
        TrainCommand::Cvae(args) => cvae::run(&args),
        TrainCommand::Shared(args) => shared::run(&args),
    }
}
