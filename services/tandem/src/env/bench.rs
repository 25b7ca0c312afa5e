//! `tandem env bench`: vectorised-environment throughput with features.

use std::time::Instant;

use anyhow::{Result, ensure};
use clap::Args;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tandem_env::{Action, VecEnv};

use super::args::ConfigArg;

/// Arguments of `tandem env bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Total environment steps to take.
    #[arg(long, default_value_t = 50_000_000)]
    steps: u64,
    /// Environments stepped together.
    #[arg(long, default_value_t = 64)]
    envs: usize,
    /// Seed of the layouts and the random actions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    config: ConfigArg,
}

#[derive(Serialize)]
struct BenchOutput {
    steps: u64,
    envs: usize,
    wall_s: f64,
    steps_per_sec: f64,
}

/// Steps random actions on one thread, computing features every step as
/// training does, and prints `{"steps_per_sec": X, …}`.
pub fn run(args: &BenchArgs) -> Result<()> {
    ensure!(args.envs > 0, "--envs must be at least 1");
    ensure!(args.steps > 0, "--steps must be at least 1");
    let config = args.config.load()?;
    let mut env = VecEnv::new(config, args.envs, args.seed);
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed ^ 0x5eed);
    let mut actions = vec![Action::Left; args.envs];
    let rounds = args.steps.div_ceil(args.envs as u64);
    let start = Instant::now();
    for _ in 0..rounds {
        // Two random bits per action, 32 actions per draw.
        for chunk in actions.chunks_mut(32) {
            let mut bits = rng.next_u64();
            for a in chunk {
                *a = Action::ALL[(bits & 3) as usize];
                bits >>= 2;
            }
        }
        env.step(&actions);
    }
    let wall_s = start.elapsed().as_secs_f64();
    let steps = rounds * args.envs as u64;
    let out = BenchOutput {
        steps,
        envs: args.envs,
        wall_s,
        steps_per_sec: steps as f64 / wall_s,
    };
    println!("{}", serde_json::to_string(&out)?);
    Ok(())
}
