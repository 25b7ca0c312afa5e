//! `tandem train shared` (Stage III) and the Stage IV table it ends with.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, ensure};
use clap::Args;
use serde::Serialize;
use tandem_env::human::Preset;
use tandem_env::{AssistConfig, GridConfig};
use tandem_models::{Cvae, Features, InputLayout, Policy, save_policy};
use tandem_trainer::record::replay_table;
use tandem_trainer::report::{plot_curves, write_csv};
use tandem_trainer::shared::{
    Setup, SharedConfig, StageFourRow, Z1Mode, shared_inputs, stage_four, table_metrics,
    train_shared,
};

use super::cvae::read_records;
use super::progress;
use crate::env::ConfigArg;

/// The humans of the paper's Stage IV.
pub const STAGE_FOUR_HUMANS: [Preset; 3] = [Preset::Random, Preset::Medium, Preset::LeastNoisy];

/// Arguments of `tandem train shared`.
#[derive(Debug, Args)]
pub struct SharedArgs {
    /// The Stage I policy (surrogate optimum and initialisation).
    #[arg(long, value_name = "DIR")]
    pretrained: PathBuf,
    /// The Stage II cVAE whose encoder gives z1.
    #[arg(long, value_name = "DIR")]
    cvae: PathBuf,
    /// The simulated human to train with.
    #[arg(long, default_value = "expert")]
    human: Preset,
    /// Train with a replay human built from recorded trials (JSONL) instead.
    #[arg(long, value_name = "FILE", conflicts_with = "human")]
    replay: Option<PathBuf>,
    /// Environment steps (the paper: 5e5).
    #[arg(long, default_value_t = 500_000)]
    steps: u64,
    /// Weight of the grid reward R1.
    #[arg(long, default_value_t = 10.0)]
    c1: f64,
    /// Weight of the agreement reward R2.
    #[arg(long, default_value_t = 10.0)]
    c2: f64,
    /// Let human actions override the agent's with this probability
    /// (`--override` alone: 0.8).
    #[arg(long = "override", num_args = 0..=1, default_missing_value = "0.8")]
    override_p: Option<f64>,
    /// Zero z1 before the policy sees it (the paper's ablation).
    #[arg(long)]
    zero_z1: bool,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Stage IV tests per human after training.
    #[arg(long, default_value_t = 10)]
    tests: usize,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    config: ConfigArg,
}

/// Loads the Stage I policy and the cVAE, checked against the grid.
pub fn load_setup(
    grid: &GridConfig,
    assist: AssistConfig,
    pretrained: &Path,
    cvae: &Path,
    z1: Z1Mode,
) -> Result<Setup> {
    let surrogate = Policy::load(pretrained)
        .with_context(|| format!("loading Stage I policy {}", pretrained.display()))?;
    surrogate.manifest().check(grid, InputLayout::Grid)?;
    let (cvae, _) =
        Cvae::load(cvae, grid).with_context(|| format!("loading cVAE {}", cvae.display()))?;
    Ok(Setup {
        grid: *grid,
        assist,
        surrogate: surrogate.net().clone(),
        cvae: Some(cvae),
        z1,
    })
}

/// The reward scale the Stage I policy was trained with (its manifest), 1 if
/// the manifest does not say.
fn pretrain_reward_scale(dir: &Path) -> Result<f32> {
    let policy = Policy::load(dir)?;
    Ok(policy.manifest().training["ppo"]["reward_scale"]
        .as_f64()
        .map_or(1.0, |s| s as f32))
}

/// Prints a Stage IV table for people.
pub fn print_table(rows: &[StageFourRow]) {
    println!(
        "{:<12} {:>5} {:>8} {:>7} {:>9} {:>9} {:>8} {:>10}",
        "human", "tests", "success", "steps", "ha_inter", "aa_follow", "follow%", "return"
    );
    for r in rows {
        println!(
            "{:<12} {:>5} {:>8.2} {:>7.1} {:>9.1} {:>9.1} {:>7.1}% {:>10.1}",
            r.human.name(),
            r.tests,
            r.success_rate,
            r.mean_steps,
            r.mean_ha_interactions,
            r.mean_aa_followed,
            100.0 * r.follow_rate,
            r.mean_return
        );
    }
}

#[derive(Serialize)]
struct Summary<'a> {
    steps: u64,
    wall_s: f64,
    spr: f64,
    stage_four: &'a [StageFourRow],
    out: String,
}

/// Trains `π_sh`, runs Stage IV, saves.
pub fn run(args: &SharedArgs) -> Result<()> {
    ensure!(args.steps > 0, "--steps must be at least 1");
    ensure!(args.tests > 0, "--tests must be at least 1");
    let grid = args.config.load()?;
    let assist = AssistConfig {
        c1: args.c1,
        c2: args.c2,
        override_p: args.override_p,
    };
    assist.validate()?;
    let z1 = if args.zero_z1 {
        Z1Mode::Zeroed
    } else {
        Z1Mode::On
    };
    let setup = load_setup(&grid, assist, &args.pretrained, &args.cvae, z1)?;
    let config = SharedConfig {
        grid,
        assist,
        human: args.human,
        replay: args.replay.as_ref().map(|p| p.display().to_string()),
        z1,
        steps: args.steps,
        seed: args.seed,
        ..SharedConfig::default()
    };
    let bar = progress::bar(args.steps, "stage III");
    let pretrain_scale = pretrain_reward_scale(&args.pretrained)?;
    let replay = match &args.replay {
        Some(path) => {
            let table = replay_table(&read_records(path)?);
            ensure!(
                !table.is_empty(),
                "{} holds no human actions to replay",
                path.display()
            );
            Some(table)
        }
        None => None,
    };
    let trained = train_shared(
        &config,
        &setup.surrogate,
        pretrain_scale,
        setup.cvae.clone(),
        replay.as_ref(),
        |p| {
            progress::show(&bar, p);
            true
        },
    );
    bar.finish_and_clear();
    let rows = stage_four(
        &setup,
        &trained.net,
        &STAGE_FOUR_HUMANS,
        args.tests,
        args.seed + 1,
    );
    let mut metrics = table_metrics(&rows);
    metrics.insert("spr".to_owned(), trained.progress.spr);
    metrics.insert("steps".to_owned(), trained.progress.steps as f64);
    let features = Features {
        layout: InputLayout::Assist,
        len: shared_inputs(&grid),
        grid,
    };
    save_policy(
        &args.out,
        &trained.net,
        features,
        serde_json::to_value(&config)?,
        metrics,
    )
    .with_context(|| format!("saving to {}", args.out.display()))?;
    write_csv(&args.out.join("metrics.csv"), &trained.curve)?;
    plot_curves(&args.out.join("curves.png"), "Stage III", &trained.curve)?;
    if args.json {
        let summary = Summary {
            steps: trained.progress.steps,
            wall_s: trained.progress.wall_s,
            spr: trained.progress.spr,
            stage_four: &rows,
            out: args.out.display().to_string(),
        };
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        println!(
            "Stage III: {} steps in {:.1} s ({:.0} samples/s); saved to {}",
            trained.progress.steps,
            trained.progress.wall_s,
            trained.progress.spr,
            args.out.display()
        );
        print_table(&rows);
    }
    Ok(())
}
