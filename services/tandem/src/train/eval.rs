//! `tandem eval`: score a saved policy against the exact planner.

use std::path::PathBuf;

use anyhow::{Context, Result, ensure};
use clap::Args;
use tandem_env::GuardRule;
use tandem_models::{InputLayout, Policy};
use tandem_trainer::eval::distinct_layouts;
use tandem_trainer::pipeline::SharedInputs;
use tandem_trainer::pretrain::evaluate_policy;
use tandem_trainer::shaping::{
    Comparison, VALIDATION_SEED, compare, stage_four_layout, test_episodes, validation_for,
};
use tandem_trainer::shared::{SharedConfig, Z1Mode};

use super::shared::{STAGE_FOUR_HUMANS, print_members, print_rows};

use crate::env::{ConfigArg, load_layout};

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
    /// For a shared policy: zero z1 before the policy sees it.
    #[arg(long)]
    zero_z1: bool,
    /// How the agent turns its policy's preferences into actions: `guarded`
    /// (never a blocked or out-of-bounds action again, the least-tried way
    /// out of a cell it comes back to; what the platform's agent does),
    /// `blocked` (only the first half), or `greedy` (the paper's argmax).
    #[arg(long, default_value = "guarded")]
    guard: GuardRule,
    /// For a shared policy: the paper's Stage IV tables instead — this many
    /// tests per human on one fixed start layout (`--layout`, else the
    /// Stage IV layout like the paper's: 26 optimal steps on three trips; on
    /// a grid of another shape the first held-out layout of `--seed`), each
    /// test listed, with the AA/HA/executed
    /// sequences of the first.
    #[arg(long, value_name = "N")]
    tests: Option<usize>,
    /// The fixed start layout of `--tests` (JSON).
    #[arg(long, value_name = "FILE", requires = "tests")]
    layout: Option<PathBuf>,
    /// Print JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Grid configuration; defaults to the one the policy was trained on.
    #[command(flatten)]
    config: ConfigArg,
}

/// Prints `{"success_rate","return_ratio","mean_steps","failures"}`.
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
    let summary = evaluate_policy(&mut policy, &grid, args.layouts, args.seed, args.guard);
    if args.json {
        let (low, high) = summary.failures.interval();
        println!(
            "{}",
            serde_json::json!({
                "success_rate": summary.success_rate,
                "return_ratio": summary.return_ratio,
                "mean_steps": summary.mean_steps,
                "layouts": summary.episodes,
                "guard": args.guard,
                "failures": summary.failures,
                "failure_interval": [low, high],
            })
        );
    } else {
        println!(
            "{} layouts ({}): success {:.3}, return ratio {:.3}, mean steps {:.1}; failures {}",
            summary.episodes,
            args.guard.name(),
            summary.success_rate,
            summary.return_ratio,
            summary.mean_steps,
            summary.failures.describe()
        );
    }
    Ok(())
}

/// A shared policy on `--layouts` held-out layouts per human, beside the
/// human alone, the Stage I policy and the copilot on the same episodes.
fn stage_four(args: &EvalArgs, policy: &Policy, grid: &tandem_env::GridConfig) -> Result<()> {
    policy.manifest().check(grid, InputLayout::Assist)?;
    let (Some(surrogate), Some(cvae)) = (&args.surrogate, &args.cvae) else {
        anyhow::bail!("a shared policy needs --surrogate DIR (Stage I) and --cvae DIR (Stage II)");
    };
    let trained: SharedConfig = serde_json::from_value(policy.manifest().training.clone())
        .context("the shared policy's manifest lacks its Stage III configuration")?;
    let z1 = if args.zero_z1 {
        Z1Mode::Zeroed
    } else {
        trained.z1
    };
    let setup = SharedInputs::load(surrogate, cvae, Some(grid))
        .with_context(|| {
            format!(
                "loading the Stage I policy {} and the cVAE {}",
                surrogate.display(),
                cvae.display()
            )
        })?
        .setup(&SharedConfig { z1, ..trained });
    if let Some(n) = args.tests {
        ensure!(n > 0, "--tests must be at least 1");
        let layout = match &args.layout {
            Some(path) => load_layout(grid, path)?,
            // The paper-like Stage IV layout, on a grid of its shape.
            None => stage_four_layout(grid)
                .unwrap_or_else(|_| distinct_layouts(grid, 1, args.seed).remove(0)),
        };
        let tests = test_episodes(&vec![layout.clone(); n], &STAGE_FOUR_HUMANS, args.seed);
        let validation = validation_for(grid, &tests, VALIDATION_SEED + args.seed);
        let comparison = compare(&setup, policy.net(), &tests, &validation, args.guard);
        if args.json {
            println!("{}", serde_json::to_string(&comparison)?);
        } else {
            println!("start layout {}", serde_json::to_string(&layout)?);
            print_paper_tables(&comparison);
            print_rows(&comparison.rows);
            print_members(&comparison);
        }
        return Ok(());
    }
    let layouts = distinct_layouts(grid, args.layouts, args.seed);
    let tests = test_episodes(&layouts, &STAGE_FOUR_HUMANS, args.seed);
    let validation = validation_for(grid, &tests, VALIDATION_SEED + args.seed);
    let comparison = compare(&setup, policy.net(), &tests, &validation, args.guard);
    if args.json {
        println!("{}", serde_json::to_string(&comparison)?);
    } else {
        println!(
            "{} layouts per human, R1 {}, c = [{}, {}]; copilot α = {}",
            layouts.len(),
            setup.assist.r1_scale,
            setup.assist.c1,
            setup.assist.c2,
            comparison.copilot_alpha
        );
        print_rows(&comparison.rows);
        print_members(&comparison);
    }
    Ok(())
}

/// The paper's Tables 2–7 for `π_sh`: per human, the first test's sequences,
/// then every test and the averages.
fn print_paper_tables(c: &Comparison) {
    let seq = |v: &[i8]| format!("{v:?}");
    for row in c.rows.iter().filter(|r| r.team == "shared") {
        println!("\n{} human", row.human.name());
        if let Some(first) = row.results.first() {
            println!("  AA sequence   {}", seq(&first.aa));
            println!("  HA sequence   {}", seq(&first.ha));
            println!("  executed      {}", seq(&first.executed));
        }
        println!(
            "  {:>4} {:>6} {:>8} {:>9} {:>9} {:>8}",
            "test", "steps", "HA inter", "AA follow", "reward", "success"
        );
        for (i, r) in row.results.iter().enumerate() {
            println!(
                "  {:>4} {:>6} {:>8} {:>9} {:>9.1} {:>8}",
                i,
                r.steps,
                r.ha_interactions,
                r.aa_followed,
                r.return_,
                u8::from(r.success)
            );
        }
        println!(
            "  {:>4} {:>6.1} {:>8.1} {:>9.1} {:>9.1} {:>8.2}",
            "avg.",
            row.mean_steps,
            row.mean_ha_interactions,
            row.mean_aa_followed,
            row.mean_return,
            row.success_rate
        );
    }
    println!();
}
