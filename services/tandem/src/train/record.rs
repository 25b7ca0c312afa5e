//! `tandem train record`: simulated manual trials (Stage II data) as JSONL.

use std::fs::OpenOptions;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::{Context, Result, ensure};
use clap::Args;
use tandem_env::human::{GreedyPolicy, Preset};
use tandem_models::{InputLayout, Policy};
use tandem_trainer::record::record_manual;

use crate::env::ConfigArg;

/// Arguments of `tandem train record`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// The simulated human: expert, least-noisy, medium or random.
    #[arg(long)]
    human: Preset,
    /// Trials to record.
    #[arg(long, default_value_t = 40)]
    episodes: usize,
    /// Seed of layouts and the human.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A policy whose greedy suggestion is recorded as the agent's action.
    #[arg(long, value_name = "DIR")]
    agent: Option<PathBuf>,
    /// JSONL file to write (appended to with --append).
    #[arg(long)]
    out: PathBuf,
    /// Append to the file instead of replacing it.
    #[arg(long)]
    append: bool,
    #[command(flatten)]
    config: ConfigArg,
}

/// Records the trials and writes one JSON object per step.
pub fn run(args: &RecordArgs) -> Result<()> {
    ensure!(args.episodes > 0, "--episodes must be at least 1");
    let grid = args.config.load()?;
    let mut agent = args
        .agent
        .as_ref()
        .map(|dir| -> Result<Policy> {
            let p = Policy::load(dir).with_context(|| format!("loading {}", dir.display()))?;
            p.manifest().check(&grid, InputLayout::Grid)?;
            Ok(p)
        })
        .transpose()?;
    let mut human = args.human.build();
    let records = record_manual(
        &grid,
        human.as_mut(),
        args.human.name(),
        args.episodes,
        args.seed,
        agent.as_mut().map(|p| p as &mut dyn GreedyPolicy),
    );
    let file = OpenOptions::new()
        .create(true)
        .write(true)
        .append(args.append)
        .truncate(!args.append)
        .open(&args.out)
        .with_context(|| format!("opening {}", args.out.display()))?;
    let mut out = BufWriter::new(file);
    for r in &records {
        serde_json::to_writer(&mut out, r)?;
        writeln!(out)?;
    }
    out.flush()?;
    eprintln!(
        "recorded {} trials ({} steps) of the {} human to {}",
        args.episodes,
        records.len(),
        args.human,
        args.out.display()
    );
    Ok(())
}
