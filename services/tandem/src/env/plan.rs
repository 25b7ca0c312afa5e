//! `tandem env plan`: the exact planner's optimum for a layout.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;
use tandem_env::{GridWorld, plan};

use super::{ConfigArg, load_layout};

/// Arguments of `tandem env plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Layout file, `{"trees": [[…n_r], …n_c]}`.
    #[arg(long, value_name = "FILE")]
    layout: PathBuf,
    #[command(flatten)]
    config: ConfigArg,
}

#[derive(Serialize)]
struct PlanOutput {
    #[serde(rename = "return")]
    return_: i64,
    actions: Vec<usize>,
}

/// Prints `{"return": R, "actions": [...]}`.
pub fn run(args: &PlanArgs) -> Result<()> {
    let config = args.config.load()?;
    let layout = load_layout(&config, &args.layout)?;
    let world = GridWorld::new(config, &layout);
    let plan = plan(&world).with_context(|| format!("planning {}", args.layout.display()))?;
    if plan.actions.len() > config.max_steps as usize {
        tracing::warn!(
            steps = plan.actions.len(),
            max_steps = config.max_steps,
            "the optimal plan is longer than an episode may run"
        );
    }
    let out = PlanOutput {
        return_: plan.return_,
        actions: plan.actions.iter().map(|a| a.index()).collect(),
    };
    println!("{}", serde_json::to_string(&out)?);
    Ok(())
}
