//! `tandem env plan`: the exact planner's optimum for a layout; with
//! `--options`, the same plan as π_E's options and clusters, timed by π_MA.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;
use tandem_env::arm::{MachineConfig, Site};
use tandem_env::{GridWorld, option_plan, plan};
use tandem_trainer::report::plot_episode;

use super::args::{ConfigArg, load_layout};

/// Arguments of `tandem env plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Layout file, `{"trees": [[…n_r], …n_c]}`.
    #[arg(long, value_name = "FILE")]
    layout: PathBuf,
    #[command(flatten)]
    config: ConfigArg,
    /// Also print every step as options (O1's motion, O2's operation, their
    /// seconds) and the plan's clusters (trees cut between two deposits).
    #[arg(long)]
    options: bool,
    /// Machine configuration (JSON: `crane`, `region`, `operations`; missing
    /// fields take the defaults); with `--options`.
    #[arg(long, value_name = "FILE", requires = "options")]
    machine: Option<PathBuf>,
    /// Also draw the plan (key points, envelope, clusters, the crane) into
    /// this PNG; with `--options`.
    #[arg(long, value_name = "PNG", requires = "options")]
    figure: Option<PathBuf>,
}

#[derive(Serialize)]
struct PlanOutput {
    #[serde(rename = "return")]
    return_: i64,
    actions: Vec<usize>,
}

/// Prints `{"return": R, "actions": [...]}`; with `--options` also
/// `"steps"`, `"clusters"` and `"time_s"`.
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
    let mut json = serde_json::to_value(&out)?;
    if args.options {
        let machine = match &args.machine {
            None => MachineConfig::default(),
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading {}", path.display()))?;
                serde_json::from_str(&text)
                    .with_context(|| format!("machine configuration {}", path.display()))?
            }
        };
        let site = Site::new(&config, machine).context("this machine cannot work this grid")?;
        let options = option_plan(&world, &site, &plan).context("replaying the plan")?;
        if let Some(png) = &args.figure {
            plot_episode(png, "The exact plan", &world, &site, &options)
                .with_context(|| format!("drawing {}", png.display()))?;
        }
        let options = serde_json::to_value(&options)?;
        for key in ["steps", "clusters", "time_s"] {
            json[key] = options[key].clone();
        }
    }
    println!("{json}");
    Ok(())
}
