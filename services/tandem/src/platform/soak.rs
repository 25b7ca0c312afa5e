//! `tandem bench soak`: many trials for minutes, then an audit of what was
//! kept.
//!
//! It starts `tandem up` as a child process (as `bench platform` does) and
//! keeps `--concurrent` recorded trials of simulated humans running for
//! `--minutes`, each watched: every streamed step is counted per trial (a
//! step out of order on the stream is an error), the interval between two
//! steps of a trial (the server's timestamps) is its step latency, and the
//! server's RSS is sampled every `--sample-seconds`. Then it stops the
//! server (SIGTERM) and audits its datastore: per trial, streamed steps
//! that are not stored (lost), steps stored twice (duplicated), step numbers
//! missing below the highest stored (gaps), streamed steps a trial ended
//! without acknowledging as durable, and the trials and steps left
//! INTERRUPTED. The command fails when anything was lost, duplicated, out
//! of order or never acknowledged.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use serde::Serialize;
use tandem_datastore::{Datastore, StepCount, TrialFilter};
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::{self, WatchTrialRequest, trial_event};
use tandem_serve::channel;
use tandem_serving::auth::{AuthChannel, Bearer};
use tokio_stream::StreamExt;

use super::bench::{rss_kb, shared, simulated, start, start_server};
use super::latency::{Percentiles, percentiles};

/// Arguments of `tandem bench soak`.
#[derive(Debug, Args)]
pub struct SoakArgs {
    /// How long trials are started for (the last ones then run to their end).
    #[arg(long, default_value_t = 10.0)]
    minutes: f64,
    /// Trials running at once.
    #[arg(long, default_value_t = 1000)]
    concurrent: usize,
    /// The simulated human.
    #[arg(long, value_parser = ["expert", "least-noisy", "medium", "random"], default_value = "medium")]
    human: String,
    /// Seconds between two samples of the server's memory.
    #[arg(long, default_value_t = 10.0)]
    sample_seconds: f64,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// One sample of the server's memory.
#[derive(Debug, Serialize)]
struct Sample {
    t_s: f64,
    rss_mb: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    minutes: f64,
    concurrent: usize,
    human: String,
    trials: usize,
    steps_streamed: u64,
    steps_stored: u64,
    lost_steps: u64,
    duplicated_steps: u64,
    gap_steps: u64,
    out_of_order_steps: u64,
    unacknowledged_steps: u64,
    interrupted_trials: usize,
    interrupted_steps: u64,
    throughput_steps_per_s: f64,
    step_latency: Percentiles,
    memory: Vec<Sample>,
    machine: String,
}

/// What one worker saw: per trial its streamed steps, the intervals
/// between them (µs), the steps that came out of order and those never
/// acknowledged as durable.
#[derive(Debug, Default)]
struct Seen {
    steps: Vec<(String, u32)>,
    intervals: Vec<f64>,
    out_of_order: u64,
    /// Streamed steps the trial ended without saying were durable.
    unacknowledged: u64,
}

/// Runs one watched trial after another until `deadline`.
async fn worker(
    ch: AuthChannel,
    human: String,
    first_seed: u64,
    deadline: Instant,
) -> Result<Seen> {
    let mut c = OrchestratorClient::new(ch);
    let mut seen = Seen::default();
    let mut seed = first_seed;
    while Instant::now() < deadline {
        seed += 1;
        let trial = start(&mut c, shared(&simulated(&human), seed)).await?;
        let mut events = c
            .watch_trial(WatchTrialRequest {
                id: trial.id.clone(),
            })
            .await?
            .into_inner();
        let (mut next, mut last_us, mut durable) = (0u32, None, 0u32);
        while let Some(event) = events.next().await {
            match event?.kind {
                Some(trial_event::Kind::Step(s)) => {
                    seen.out_of_order += u64::from(s.step != next);
                    next = s.step + 1;
                    let at = s.time.as_ref().map_or(0, tandem_wire::micros_of_timestamp);
                    if let Some(before) = last_us.replace(at) {
                        seen.intervals.push((at - before) as f64);
                    }
                }
                Some(trial_event::Kind::Durable(d)) => durable = d.steps,
                Some(trial_event::Kind::Ended(_)) => break,
                None => {}
            }
        }
        seen.unacknowledged += u64::from(next.saturating_sub(durable));
        seen.steps.push((trial.id, next));
    }
    Ok(seen)
}

/// Stops `pid` with SIGTERM (the server flushes its records) and waits.
fn terminate(server: &mut super::bench::Server) -> Result<()> {
    let status = std::process::Command::new("kill")
        .args(["-TERM", &server.child.id().to_string()])
        .status()
        .context("kill -TERM")?;
    if !status.success() {
        bail!("kill -TERM failed");
    }
    let exit = server.child.wait()?;
    if !exit.success() {
        bail!("the server exited with {exit} on SIGTERM");
    }
    Ok(())
}

/// Keeps `--concurrent` trials running on the orchestrator at `addr` for
/// `--minutes`, sampling the memory of process `pid`: what each worker
/// saw, the samples, and the seconds it took.
async fn play(args: &SoakArgs, addr: &str, pid: u32) -> Result<(Vec<Seen>, Vec<Sample>, f64)> {
    let ch = channel(addr, &Bearer::default())?;
    let began = Instant::now();
    let deadline = began + Duration::from_secs_f64(args.minutes * 60.0);
    let mut workers = tokio::task::JoinSet::new();
    for w in 0..args.concurrent {
        let (ch, human) = (ch.clone(), args.human.clone());
        workers.spawn(worker(ch, human, w as u64 * 1_000_000_000, deadline));
    }
    let mut memory = vec![Sample {
        t_s: 0.0,
        rss_mb: rss_kb(pid)? / 1024.0,
    }];
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(args.sample_seconds));
    ticker.tick().await;
    let mut seen = Vec::with_capacity(args.concurrent);
    while !workers.is_empty() {
        tokio::select! {
            _ = ticker.tick() => memory.push(Sample {
                t_s: began.elapsed().as_secs_f64(),
                rss_mb: rss_kb(pid)? / 1024.0,
            }),
            done = workers.join_next() => {
                if let Some(done) = done {
                    seen.push(done??);
                }
            }
        }
    }
    let elapsed = began.elapsed().as_secs_f64();
    memory.push(Sample {
        t_s: elapsed,
        rss_mb: rss_kb(pid)? / 1024.0,
    });
    Ok((seen, memory, elapsed))
}

/// What the datastore in `db` kept: each trial's step counts, and the
/// trials that ended interrupted.
async fn kept(db: &std::path::Path) -> Result<(HashMap<String, StepCount>, Vec<String>)> {
    let url = format!("sqlite://{}", db.display());
    let store = Datastore::connect(&url).await?;
    let stored: HashMap<String, _> = store
        .step_counts()
        .await?
        .into_iter()
        .map(|c| (c.trial_id.clone(), c))
        .collect();
    let rows = store.list_trials(&TrialFilter::default()).await?;
    store.close().await;
    let interrupted = rows
        .into_iter()
        .filter(|t| t.outcome == Some(v1::TrialOutcome::Interrupted))
        .map(|t| t.id)
        .collect();
    Ok((stored, interrupted))
}

/// Runs the soak.
pub async fn run(args: &SoakArgs) -> Result<()> {
    let positive = |x: f64| x.is_finite() && x > 0.0;
    if args.concurrent == 0 || !positive(args.minutes) || !positive(args.sample_seconds) {
        bail!("--concurrent, --minutes and --sample-seconds must be positive");
    }
    let mut server = start_server(None)?;
    let pid = server.child.id();
    let (seen, memory, elapsed) = play(args, &server.addr, pid).await?;
    terminate(&mut server)?;

    let (stored, interrupted) = kept(&server.data.path().join("tandem.db")).await?;
    let (mut lost, mut streamed, mut trials) = (0, 0, 0);
    let (mut intervals, mut out_of_order, mut unacknowledged) = (Vec::new(), 0, 0);
    for s in seen {
        for (id, n) in &s.steps {
            let kept = stored.get(id).map_or(0, |c| c.distinct);
            lost += u64::from(*n).saturating_sub(kept);
            streamed += u64::from(*n);
        }
        trials += s.steps.len();
        intervals.extend(s.intervals);
        out_of_order += s.out_of_order;
        unacknowledged += s.unacknowledged;
    }
    let report = Report {
        minutes: args.minutes,
        concurrent: args.concurrent,
        human: args.human.clone(),
        trials,
        steps_streamed: streamed,
        steps_stored: stored.values().map(|c| c.rows).sum(),
        lost_steps: lost,
        duplicated_steps: stored.values().map(|c| c.rows - c.distinct).sum(),
        gap_steps: stored
            .values()
            .map(|c| (u64::from(c.last) + 1).saturating_sub(c.distinct))
            .sum(),
        out_of_order_steps: out_of_order,
        unacknowledged_steps: unacknowledged,
        interrupted_trials: interrupted.len(),
        interrupted_steps: interrupted
            .iter()
            .filter_map(|id| stored.get(id))
            .map(|c| c.rows)
            .sum(),
        throughput_steps_per_s: streamed as f64 / elapsed,
        step_latency: percentiles(intervals),
        memory,
        machine: crate::machine::cpu_and_cores(),
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print(&report);
    }
    let bad = report.lost_steps
        + report.duplicated_steps
        + report.gap_steps
        + report.out_of_order_steps
        + report.unacknowledged_steps;
    if bad > 0 {
        bail!("{bad} steps were lost, duplicated, missing, out of order or never durable");
    }
    Ok(())
}

fn print(r: &Report) {
    println!(
        "soak             {:.1} min, {} concurrent {} humans: {} trials, {:.0} steps/s",
        r.minutes, r.concurrent, r.human, r.trials, r.throughput_steps_per_s
    );
    println!(
        "steps            {} streamed, {} stored: {} lost, {} duplicated, {} gaps, {} out of order, {} never acknowledged durable",
        r.steps_streamed,
        r.steps_stored,
        r.lost_steps,
        r.duplicated_steps,
        r.gap_steps,
        r.out_of_order_steps,
        r.unacknowledged_steps
    );
    println!(
        "interrupted      {} trials, {} steps",
        r.interrupted_trials, r.interrupted_steps
    );
    println!(
        "step latency     p50 {:.0} µs  p99 {:.0} µs  ({} intervals)",
        r.step_latency.p50_us, r.step_latency.p99_us, r.step_latency.samples
    );
    let memory: Vec<String> = r
        .memory
        .iter()
        .map(|s| format!("{:.0}s {:.0} MB", s.t_s, s.rss_mb))
        .collect();
    println!("server RSS       {}", memory.join(", "));
    println!("machine          {}", r.machine);
}
