//! `tandem eval`: score a saved policy against the exact planner.

use std::path::PathBuf;

use anyhow::{Context, Result, ensure};
use clap::Args;
use tandem_models::{InputLayout, Policy};
use tandem_trainer::pretrain::evaluate_policy;
use tandem_trainer::shared::{SharedConfig, stage_four as run_stage_four};

use super::shared::{STAGE_FOUR_HUMANS, load_setup, print_table};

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
    /// For a shared policy (Stage IV): the Stage I surrogate.
    #[arg(long, value_name = "DIR")]
    surrogate: Option<PathBuf>,
    /// For a shared policy (Stage IV): the cVAE.
    #[arg(long, value_name = "DIR")]
    cvae: Option<PathBuf>,
    /// For a shared policy: tests per human (the paper: 10).
    #[arg(long, default_value_t = 10)]
    tests: usize,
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
    if policy.manifest().features.layout == InputLayout::Assist {
        return stage_four(args, &policy, &grid);
    }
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

/// Stage IV for a shared policy: each human of the paper, `--tests` episodes.
fn stage_four(args: &EvalArgs, policy: &Policy, grid: &tandem_env::GridConfig) -> Result<()> {
    policy.manifest().check(grid, InputLayout::Assist)?;
    let (Some(surrogate), Some(cvae)) = (&args.surrogate, &args.cvae) else {
        anyhow::bail!("a shared policy needs --surrogate DIR (Stage I) and --cvae DIR (Stage II)");
    };
    ensure!(args.tests > 0, "--tests must be at least 1");
    let trained: SharedConfig = serde_json::from_value(policy.manifest().training.clone())
        .context("the shared policy's manifest lacks its Stage III configuration")?;
    let setup = load_setup(grid, trained.assist, surrogate, cvae, trained.z1)?;
    let rows = run_stage_four(
        &setup,
        policy.net(),
        &STAGE_FOUR_HUMANS,
        args.tests,
        args.seed,
    );
    if args.json {
        println!("{}", serde_json::to_string(&rows)?);
    } else {
        print_table(&rows);
    }
    Ok(())
}
