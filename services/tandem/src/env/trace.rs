//! `tandem env trace`: replay an action list, one JSON object per step.

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use serde::Serialize;
use tandem_env::{Action, GridWorld, Observation};

use super::args::{ConfigArg, load_layout};

/// Arguments of `tandem env trace`.
#[derive(Debug, Args)]
pub struct TraceArgs {
    /// Layout file, `{"trees": [[…n_r], …n_c]}`.
    #[arg(long, value_name = "FILE")]
    layout: PathBuf,
    /// Comma-separated actions: 0 left, 1 right, 2 front, 3 back.
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true, num_args = 1..)]
    actions: Vec<i64>,
    #[command(flatten)]
    config: ConfigArg,
}

/// One line of the trace: the step and the state after it.
#[derive(Serialize)]
struct TraceLine {
    step: u32,
    action: usize,
    reward: i32,
    event: &'static str,
    pos: [u16; 2],
    payload: u8,
    trees: Vec<Vec<u8>>,
    s3: Vec<i16>,
    terminated: bool,
    truncated: bool,
}

/// Validates the whole action list first, so a bad list prints no partial trace.
pub fn run(args: &TraceArgs) -> Result<()> {
    let config = args.config.load()?;
    let layout = load_layout(&config, &args.layout)?;
    let actions = args
        .actions
        .iter()
        .enumerate()
        .map(|(i, &a)| Action::from_index(a).with_context(|| format!("action #{}", i + 1)))
        .collect::<Result<Vec<_>>>()?;
    let mut world = GridWorld::new(config, &layout);
    let mut lines = Vec::with_capacity(actions.len());
    for (i, &action) in actions.iter().enumerate() {
        if world.is_done() {
            bail!(
                "action #{} ({}) comes after the episode ended at step {}",
                i + 1,
                action.index(),
                world.steps()
            );
        }
        let outcome = world.step(action)?;
        let obs = Observation::of(&world);
        lines.push(TraceLine {
            step: world.steps(),
            action: action.index(),
            reward: outcome.reward,
            event: outcome.event.name(),
            pos: obs.pos,
            payload: obs.payload,
            trees: world.trees_nested(),
            s3: obs.s3,
            terminated: outcome.terminated,
            truncated: outcome.truncated,
        });
    }
    let mut out = BufWriter::new(std::io::stdout().lock());
    for line in &lines {
        serde_json::to_writer(&mut out, line)?;
        writeln!(out)?;
    }
    out.flush()?;
    Ok(())
}
