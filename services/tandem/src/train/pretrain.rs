//! `tandem train pretrain`: Stage I.

use std::path::PathBuf;

use anyhow::{Context, Result, ensure};
use clap::Args;
use serde::Serialize;
use tandem_trainer::pipeline;
use tandem_trainer::ppo::DiscountBy;
use tandem_trainer::pretrain::PretrainConfig;
use tandem_trainer::report::{plot_curves, write_csv};

use super::progress;
use crate::env::ConfigArg;

/// Arguments of `tandem train pretrain`.
#[derive(Debug, Args)]
pub struct PretrainArgs {
    /// Environment steps to train for.
    #[arg(long, default_value_t = 1_000_000)]
    steps: u64,
    /// Seed of layouts, initialisation and sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory: model.safetensors, manifest.json, metrics.csv, curves.png.
    #[arg(long)]
    out: PathBuf,
    /// Environments stepped together (the rollout stays 2048 samples).
    #[arg(long, default_value_t = 8)]
    envs: usize,
    /// Held-out layouts for the final evaluation.
    #[arg(long, default_value_t = 200)]
    eval_layouts: usize,
    /// Multiply rewards by this for learning (scores stay in grid units).
    #[arg(long, default_value_t = 0.01)]
    reward_scale: f32,
    /// Discount per this many seconds of machine time (the semi-MDP view of
    /// options, each step timed by the default crane) instead of per step.
    #[arg(long, value_name = "SECONDS")]
    discount_seconds: Option<f32>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    config: ConfigArg,
}

#[derive(Serialize)]
struct Summary {
    steps: u64,
    wall_s: f64,
    spr: f64,
    success_rate: f64,
    return_ratio: f64,
    mean_steps: f64,
    eval_layouts: usize,
    out: String,
}

/// Trains, evaluates on held-out layouts, and saves the policy.
pub fn run(args: &PretrainArgs) -> Result<()> {
    ensure!(
        args.envs > 0 && 2048 % args.envs == 0,
        "--envs must divide 2048"
    );
    ensure!(args.steps > 0, "--steps must be at least 1");
    let grid = args.config.load()?;
    let mut config = PretrainConfig {
        grid,
        steps: args.steps,
        seed: args.seed,
        eval_layouts: args.eval_layouts,
        ..PretrainConfig::default()
    };
    config.ppo.n_envs = args.envs;
    config.ppo.n_steps = 2048 / args.envs;
    config.ppo.reward_scale = args.reward_scale;
    if let Some(seconds) = args.discount_seconds {
        config.ppo.discount_by = DiscountBy::MachineTime { seconds };
    }
    config.timing().map_err(anyhow::Error::msg)?;
    let bar = progress::bar(args.steps, "stage I");
    let (result, _) = pipeline::pretrain(&config, &args.out, |p| {
        progress::show(&bar, p);
        true
    })
    .with_context(|| format!("saving to {}", args.out.display()))?;
    bar.finish_and_clear();
    let p = &result.progress;
    let eval = &result.eval;
    write_csv(&args.out.join("metrics.csv"), &result.curve)?;
    plot_curves(&args.out.join("curves.png"), "Stage I", &result.curve)?;
    let summary = Summary {
        steps: p.steps,
        wall_s: p.wall_s,
        spr: p.spr,
        success_rate: eval.success_rate,
        return_ratio: eval.return_ratio,
        mean_steps: eval.mean_steps,
        eval_layouts: eval.episodes,
        out: args.out.display().to_string(),
    };
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        println!(
            "Stage I: {} steps in {:.1} s ({:.0} samples/s); on {} held-out layouts: success {:.3}, return ratio {:.3}; saved to {}",
            summary.steps,
            summary.wall_s,
            summary.spr,
            summary.eval_layouts,
            summary.success_rate,
            summary.return_ratio,
            summary.out
        );
    }
    Ok(())
}
