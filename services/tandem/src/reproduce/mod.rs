//! `tandem reproduce`: the paper's four stages, over several seeds, through
//! the platform, into a self-contained report with H1–H4's verdicts.

mod client;
mod pipeline;
mod report;
mod stats;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, ensure};
use clap::Args;

use tandem_serve::{TokenArg, channel};

use crate::platform::{App, AppConfig};
use client::Platform;
use pipeline::{Budget, run_seed};
use report::RunInfo;

/// Arguments of `tandem reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// The whole chain with tiny budgets (a few minutes): the report's
    /// shape, not the science.
    #[arg(long)]
    quick: bool,
    /// How many seeds (default 3; 2 with --quick).
    #[arg(long)]
    seeds: Option<u64>,
    /// The first seed; the others follow it.
    #[arg(long, default_value_t = 1)]
    first_seed: u64,
    /// Where the report goes.
    #[arg(long, default_value = "reproduction")]
    out: PathBuf,
    /// A running platform (`tandem up`) to run on; default: its own
    /// in-process platform with a fresh datastore and registry. Each seed's
    /// Stage IV promotes that seed's pretrain and cVAE models to live, so on
    /// a platform with tokens this needs an admin's.
    #[arg(long, env = "TANDEM_SERVER")]
    server: Option<String>,
    #[command(flatten)]
    token: TokenArg,
}

/// Runs the reproduction and writes the report.
pub fn run(args: &ReproduceArgs) -> Result<()> {
    let seeds = args.seeds.unwrap_or(if args.quick { 2 } else { 3 });
    ensure!(seeds > 0, "--seeds must be at least 1");
    let budget = if args.quick {
        Budget::QUICK
    } else {
        Budget::FULL
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    runtime.block_on(reproduce(args, seeds, budget))
}

async fn reproduce(args: &ReproduceArgs, seeds: u64, budget: Budget) -> Result<()> {
    let started = Instant::now();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let scratch = tempfile::Builder::new()
        .prefix("tandem-reproduce-")
        .tempdir()
        .context("creating a scratch directory")?;
    let (local, address, where_) = platform_of(args, scratch.path()).await?;
    let platform = Platform::new(
        channel(&address, &args.token.bearer()?)?,
        &scratch.path().join("models"),
    );
    let say = |line: &str| {
        eprintln!(
            "[reproduce {:>6.1} s] {line}",
            started.elapsed().as_secs_f64()
        )
    };
    let mut runs = Vec::with_capacity(seeds as usize);
    let mut failure = None;
    for seed in args.first_seed..args.first_seed + seeds {
        match run_seed(&platform, &budget, seed, &say).await {
            Ok(run) => runs.push(run),
            Err(e) => {
                failure = Some(e.context(format!("seed {seed}")));
                break;
            }
        }
    }
    if let Some(local) = local {
        local.stop().await?;
    }
    if let Some(e) = failure {
        return Err(e);
    }
    let info = RunInfo {
        command: std::iter::once("tandem".to_owned())
            .chain(std::env::args().skip(1))
            .collect::<Vec<_>>()
            .join(" "),
        machine: machine(),
        platform: where_,
        wall_s: started.elapsed().as_secs_f64(),
        budget,
        quick: args.quick,
        date: date(),
    };
    let hypotheses = report::write(&args.out, &info, &runs)?;
    for h in &hypotheses {
        println!(
            "{}: {} (effect {:+.4}, 95 % CI {})",
            h.id,
            h.verdict.label(),
            h.effect.mean,
            h.effect.interval()
        );
    }
    println!(
        "report: {} ({:.0} s)",
        args.out.join("report.md").display(),
        info.wall_s
    );
    Ok(())
}

/// The platform the reproduction runs on: `--server`'s, or one of its own
/// started in `scratch` (no web UI and no shipped models: every model is
/// trained here); the address, and the platform in words for the report.
async fn platform_of(
    args: &ReproduceArgs,
    scratch: &Path,
) -> Result<(Option<App>, String, String)> {
    Ok(match &args.server {
        Some(server) => (
            None,
            server.clone(),
            format!(
                "the platform at {}",
                tandem_serving::redact::redacted(server)
            ),
        ),
        None => {
            let local = App::start(&AppConfig {
                http: None,
                shipped_models: false,
                ..AppConfig::local(&scratch.join("platform"))
            })
            .await?;
            let addr = local.grpc.to_string();
            (
                Some(local),
                addr.clone(),
                format!(
                    "its own in-process platform on {addr}: SQLite datastore, on-disk registry, every service over gRPC"
                ),
            )
        }
    })
}

/// The CPU, its cores and the memory.
fn machine() -> String {
    let memory = crate::machine::memory_gib().map_or_else(String::new, |g| format!(", {g:.0} GiB"));
    format!("{}{memory}", crate::machine::cpu_and_cores())
}

/// Today's date and time, UTC, from the system clock.
fn date() -> String {
    let mut now = prost_types::Timestamp::from(std::time::SystemTime::now());
    now.nanos = 0;
    now.to_string()
}
