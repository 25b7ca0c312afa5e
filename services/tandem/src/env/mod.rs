//! `tandem env …`: the grid world from the command line.

mod args;
mod bench;
mod plan;
mod play;
pub mod render;
mod sample;
mod trace;

use anyhow::Result;
use clap::Subcommand;

pub use args::{ConfigArg, load_layout};

/// The `env` command group.
#[derive(Debug, Subcommand)]
pub enum EnvCommand {
    /// Sample layouts: one JSON layout per line.
    Sample(sample::SampleArgs),
    /// Replay actions on a layout: one JSON object per step.
    Trace(trace::TraceArgs),
    /// The exact planner's optimal return and actions for a layout.
    Plan(plan::PlanArgs),
    /// Step random actions through the vectorised environment, with features.
    Bench(bench::BenchArgs),
    /// Play an episode in the terminal with the arrow keys.
    Play(play::PlayArgs),
}

/// Runs an `env` command.
pub fn run(cmd: EnvCommand) -> Result<()> {
    match cmd {
        EnvCommand::Sample(args) => sample::run(&args),
        EnvCommand::Trace(args) => trace::run(&args),
        EnvCommand::Plan(args) => plan::run(&args),
        EnvCommand::Bench(args) => bench::run(&args),
        EnvCommand::Play(args) => play::run(&args),
    }
}
