//! `tandem env …`: the grid world from the command line.

mod bench;
mod plan;
mod play;
pub mod render;
mod sample;
mod trace;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use tandem_env::{GridConfig, Layout};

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

/// The `--config FILE` option shared by the commands.
#[derive(Debug, Clone, Args)]
pub struct ConfigArg {
    /// Grid configuration (JSON with `n_c`, `n_r`, `p_max`, `wrap`,
    /// `max_steps`; missing fields take the defaults).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
}

impl ConfigArg {
    /// Whether `--config` was given.
    pub fn is_set(&self) -> bool {
        self.config.is_some()
    }

    /// The configuration from the file, or the defaults.
    pub fn load(&self) -> Result<GridConfig> {
        match &self.config {
            None => Ok(GridConfig::default()),
            Some(path) => {
                let text = read(path)?;
                GridConfig::from_json(&text)
                    .with_context(|| format!("in configuration {}", path.display()))
            }
        }
    }
}

/// Reads and validates a layout file against a configuration.
pub fn load_layout(config: &GridConfig, path: &Path) -> Result<Layout> {
    let text = read(path)?;
    Layout::from_json(config, &text).with_context(|| format!("in layout {}", path.display()))
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}
