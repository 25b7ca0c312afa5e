//! `tandem env sample`: seeded layouts, one JSON line each.

use std::io::{BufWriter, Write};

use anyhow::Result;
use clap::Args;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_env::Layout;

use super::args::ConfigArg;

/// Arguments of `tandem env sample`.
#[derive(Debug, Args)]
pub struct SampleArgs {
    /// Seed of the layout generator; the same seed gives the same layouts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// How many layouts to print.
    #[arg(long, default_value_t = 1)]
    count: u64,
    #[command(flatten)]
    config: ConfigArg,
}

/// Prints `count` layouts drawn from one generator seeded with `seed`.
pub fn run(args: &SampleArgs) -> Result<()> {
    let config = args.config.load()?;
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let mut out = BufWriter::new(std::io::stdout().lock());
    for _ in 0..args.count {
        let layout = Layout::sample(&config, &mut rng);
        serde_json::to_writer(&mut out, &layout)?;
        writeln!(out)?;
    }
    out.flush()?;
    Ok(())
}
