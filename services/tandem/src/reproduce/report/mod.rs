//! The reproduction report: `report.md`, a PNG per figure, the CSV behind
//! every figure and table, and `report.json` (the figures a program reads).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;

use super::pipeline::{Budget, SCENARIOS, SeedRun};
mod hypotheses;
mod learning;
mod shaping;
mod tables;
mod testing;

pub use hypotheses::{Hypothesis, hypotheses};
use hypotheses::{auc, checkpoint_auc, hypotheses_section};
use learning::{stage_one, stage_two};
use shaping::stage_three;
use testing::{reward_scale, stage_four};

/// What produced the report.
#[derive(Debug, Clone, Serialize)]
pub struct RunInfo {
    /// The command line.
    pub command: String,
    /// The machine, in words.
    pub machine: String,
    /// Where the platform ran.
    pub platform: String,
    /// Wall seconds of the whole run.
    pub wall_s: f64,
    /// The budgets.
    pub budget: Budget,
    /// Whether `--quick`.
    pub quick: bool,
    /// When, UTC.
    pub date: String,
}

/// Writes the whole report into `dir`.
///
/// # Errors
/// If a file cannot be written.
pub fn write(dir: &Path, info: &RunInfo, runs: &[SeedRun]) -> Result<Vec<Hypothesis>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let hypotheses = hypotheses(runs);
    let mut md = String::new();
    let seeds: Vec<String> = runs.iter().map(|r| r.seed.to_string()).collect();
    writeln!(md, "# Tandem: a reproduction of the paper's four stages\n")?;
    writeln!(
        md,
        "Produced by `{}` on {} ({}), {} seeds ({}), in **{:.0} s** of wall time{}.\n",
        info.command,
        info.machine,
        info.date,
        runs.len(),
        seeds.join(", "),
        info.wall_s,
        if info.quick {
            " — a `--quick` run: tiny budgets, the chain and the report's shape, not the science"
        } else {
            ""
        }
    )?;
    writeln!(
        md,
        "Every stage ran on the platform ({}): Stage I–III as trainer jobs started and watched over gRPC, Stage II's trials as simulated trials on the orchestrator recorded in its datastore and pulled back by the job, every model published to the registry and fetched back from it for the scoring below; Stage IV also as the trainer's eval job, whose test trials ran on the orchestrator. Budgets: {}. Every number with ± is a mean ± standard deviation over the seeds; every figure has its CSV beside it.\n",
        info.platform,
        serde_json::to_string(&info.budget)?
    )?;

    hypotheses_section(&mut md, dir, &hypotheses)?;
    stage_one(&mut md, dir, runs)?;
    stage_two(&mut md, dir, runs)?;
    stage_three(&mut md, dir, runs, info.budget.checkpoint_every)?;
    stage_four(&mut md, dir, runs, info.budget.platform_tests)?;
    reward_scale(&mut md, dir, runs)?;
    std::fs::write(dir.join("report.md"), md).context("writing report.md")?;
    let json = serde_json::json!({
        "info": info,
        "seeds": runs.iter().map(|r| r.seed).collect::<Vec<_>>(),
        "hypotheses": hypotheses,
        "per_seed": runs.iter().map(|r| serde_json::json!({
            "seed": r.seed,
            "stage1_success_rate": r.stage1.held_out.success_rate,
            "stage1_return_ratio": r.stage1.held_out.return_ratio,
            "stage1_final_mean_reward": r.stage1.job.curve.last().map(|p| p.mean_reward),
            "stage2_final_val_loss": r.stage2.mixed.metric("final_val_loss"),
            "stage2_probe": r.stage2.mixed.metric("probe_balanced_accuracy"),
            "stage3_auc": SCENARIOS.iter().map(|s| (s.key, auc(&r.run(s.key).job.curve))).collect::<std::collections::BTreeMap<_, _>>(),
            "stage3_checkpoint_auc": SCENARIOS.iter().map(|s| (s.key, checkpoint_auc(&r.run(s.key).job.curve))).collect::<std::collections::BTreeMap<_, _>>(),
            "stage4_platform": r.stage4.platform.job.metrics,
        })).collect::<Vec<_>>(),
    });
    std::fs::write(
        dir.join("report.json"),
        serde_json::to_string_pretty(&json)?,
    )
    .context("writing report.json")?;
    Ok(hypotheses)
}
