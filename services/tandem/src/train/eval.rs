//! `tandem eval`: score a saved policy against the exact planner.

use std::path::PathBuf;

use anyhow::{Context, Result, ensure};
use clap::Args;
use tandem_models::{InputLayout, Policy};
use tandem_trainer::pretrain::evaluate_policy;

use crate::env::ConfigArg;

/// Arguments of `tandem eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A policy directory (model.safetensors + manifest.json).
    #[arg(long)]
    policy: PathBuf,
    /// How many distinct sampled layouts to play (one greedy episode each).
    #[arg(long, default_value_t = 200)]
    layouts: usize,
    /// Seed of the layouts.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Grid configuration; defaults to the one the policy was trained on.
    #[command(flatten)]
    config: ConfigArg,
}

/// Prints `{"success_rate","return_ratio","mean_steps"}`.
pub fn run(args: &EvalArgs) -> Result<()> {
    ensure!(args.layouts > 0, "--layouts must be at least 1");
    let mut policy = Policy::load(&args.policy)
        .with_context(|| format!("loading policy {}", args.policy.display()))?;
    let grid = if args.config.is_set() {
        args.config.load()?
    } else {
        policy.manifest().features.grid
    };
    policy.manifest().check(&grid, InputLayout::Grid)?;
    let summary = evaluate_policy(&mut policy, &grid, args.layouts, args.seed);
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "success_rate": summary.success_rate,
                "return_ratio": summary.return_ratio,
                "mean_steps": summary.mean_steps,
                "layouts": summary.episodes,
            })
        );
    } else {
        println!(
            "{} layouts: success {:.3}, return ratio {:.3}, mean steps {:.1}",
            summary.episodes, summary.success_rate, summary.return_ratio, summary.mean_steps
        );
    }
    Ok(())
}
