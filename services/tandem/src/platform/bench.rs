//! `tandem bench platform`: the platform's speed, measured end to end.
//!
//! It starts `tandem up` as a child process (all services in it, talking
//! over gRPC on loopback, SQLite datastore in a temporary directory), then
//! measures from this process as a client:
//! - **client step**: a client actor's action in → the step it caused
//!   streamed back (encoder, agent, MDP and the datastore queue on the way);
//! - **cycle**: a client's action in → the next observation (includes the
//!   encoder and agent calls for the next step);
//! - **simulated step**: the interval between steps of one trial with a
//!   simulated human (each step asks the encoder, then the agent);
//! - **throughput**: steps per second over 256 concurrent simulated trials
//!   (`--human`, default medium), each recorded and watched;
//! - **idle memory**: the server's RSS growth for 1,000 open trials waiting
//!   for their human;
//! - with `--datastore URL --orchestrators 1,2,3`: the throughput again with
//!   that many `tandem orchestrator --replica` processes on the one
//!   database (the `tandem up` beside them serves the agent, encoder and
//!   registry), the trials spread over them;
//! - with `--floor`: a bare tonic echo first, in this process
//!   ([`super::floor`]), and every run's figures also as ratios to it.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use serde::Serialize;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::{
    self, JoinTrialRequest, StartTrialRequest, TerminateTrialRequest, WatchTrialRequest,
    join_trial_request, join_trial_response, trial_event,
};
use tandem_serving::auth::{AuthChannel, Bearer};
use tandem_wire::trial::{AgentSource, HumanSource, TrialRequest};
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;

use tandem_serve::channel;

use super::floor::{self, Floor, Ratios};
use super::latency::{Percentiles, percentiles};

/// Arguments of `tandem bench platform`.
#[derive(Debug, Args)]
pub struct PlatformBenchArgs {
    /// Client-actor steps to time.
    #[arg(long, default_value_t = 3000)]
    steps: usize,
    /// Concurrent simulated trials for the throughput figure.
    #[arg(long, default_value_t = 256)]
    concurrent: usize,
    /// Seconds of the throughput run.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// The simulated human of the throughput and simulated-step runs.
    #[arg(long, value_parser = ["expert", "least-noisy", "medium", "random"], default_value = "medium")]
    human: String,
    /// Idle open trials for the memory figure.
    #[arg(long, default_value_t = 1000)]
    idle: usize,
    /// Also run every figure against this datastore (`postgres://…`), after
    /// the run on SQLite, and report both side by side.
    #[arg(long, hide_env_values = true)]
    datastore: Option<String>,
    /// With `--datastore`: the throughput with this many orchestrator
    /// replicas on it, for each number given (`1,2,3`).
    #[arg(long, value_delimiter = ',', requires = "datastore")]
    orchestrators: Vec<usize>,
    /// First measure the floor, a bare tonic echo on this machine, and give
    /// the figures also as ratios to it (`vs_floor`).
    #[arg(long)]
    floor: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct Report {
    /// `sqlite`, or the other datastore's scheme.
    datastore: String,
    client_step: Percentiles,
    cycle: Percentiles,
    simulated_step: Percentiles,
    throughput_steps_per_s: f64,
    throughput_trials: usize,
    /// The server's CPU time (every thread) over the throughput run, per
    /// step: what a step costs the platform, without the share of the
    /// machine its clients (and, on PostgreSQL, the database) take.
    server_cpu_us_per_step: f64,
    human: String,
    idle_trials: usize,
    idle_rss_growth_mb: f64,
    /// With `--orchestrators`: the throughput with each number of replicas.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    replicas: Vec<Scaling>,
    /// With `--floor`: the floor's own figures, measured once before the
    /// first run (the same in every report of one run) ...
    #[serde(skip_serializing_if = "Option::is_none")]
    floor: Option<Floor>,
    /// ... and this run's figures as multiples of them.
    #[serde(skip_serializing_if = "Option::is_none")]
    vs_floor: Option<Ratios>,
    /// For another datastore than SQLite: its throughput over SQLite's in
    /// the same run.
    #[serde(skip_serializing_if = "Option::is_none")]
    throughput_vs_sqlite: Option<f64>,
    machine: String,
}

/// The throughput with several orchestrators on one datastore.
#[derive(Debug, Serialize)]
struct Scaling {
    orchestrators: usize,
    throughput_steps_per_s: f64,
    throughput_trials: usize,
}

/// `tandem up` as a child process, its data in a temporary directory.
pub(super) struct Server {
    pub(super) child: Child,
    pub(super) addr: String,
    pub(super) data: tempfile::TempDir,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `tandem up` with its SQLite file in the temporary directory, or with
/// `datastore` (a URL) instead.
pub(super) fn start_server(datastore: Option<&str>) -> Result<Server> {
    let data = tempfile::tempdir()?;
    let mut command = Command::new(std::env::current_exe()?);
    command
        .args(["up", "--grpc=127.0.0.1:0", "--http=127.0.0.1:0", "--data"])
        .arg(data.path());
    if let Some(url) = datastore {
        command.arg("--datastore").arg(url);
    }
    announced(command, data)
}

/// `tandem orchestrator --replica NAME` on `url`, its peers at `peers`.
fn start_replica(name: &str, url: &str, peers: &str) -> Result<Server> {
    let data = tempfile::tempdir()?;
    let peer = format!("http://{peers}");
    let mut command = Command::new(std::env::current_exe()?);
    command
        .args(["orchestrator", "--listen=127.0.0.1:0", "--replica", name])
        .args(["--agent", &peer, "--encoder", &peer, "--registry", &peer])
        .arg("--datastore")
        .arg(url)
        .arg("--cache")
        .arg(data.path());
    announced(command, data)
}

/// Starts `command` and reads the address its first line announces.
fn announced(mut command: Command, data: tempfile::TempDir) -> Result<Server> {
    let mut child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .context("starting tandem")?;
    let addr = announcement(&mut child)?;
    Ok(Server { child, addr, data })
}

/// The address a started `tandem` child announces on its first line of
/// stdout (piped); the rest of its stdout is drained.
pub(super) fn announcement(child: &mut Child) -> Result<String> {
    use std::io::{BufRead, BufReader};
    let mut lines = BufReader::new(child.stdout.take().context("stdout")?).lines();
    let line = lines.next().context("tandem printed nothing")??;
    let addr = line
        .split_whitespace()
        .skip_while(|w| *w != "on")
        .nth(1)
        .context("no address")?
        .to_owned();
    std::thread::spawn(move || for _ in lines {});
    Ok(addr)
}

pub(super) fn rss_kb(pid: u32) -> Result<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    let line = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .context("no VmRSS")?;
    Ok(line.split_whitespace().nth(1).context("VmRSS")?.parse()?)
}

pub(super) fn shared(human: &HumanSource, seed: u64) -> v1::TrialSpec {
    TrialRequest::new(human, &AgentSource::Live)
        .seed(Some(seed))
        .record(true)
        .build()
}

pub(super) fn client() -> HumanSource {
    HumanSource::Client("bench".into())
}

pub(super) fn simulated(name: &str) -> HumanSource {
    // `--human` only accepts preset names.
    HumanSource::Preset(name.parse().unwrap_or(tandem_env::human::Preset::Medium))
}

pub(super) async fn start(
    c: &mut OrchestratorClient<AuthChannel>,
    spec: v1::TrialSpec,
) -> Result<v1::Trial> {
    Ok(c.start_trial(StartTrialRequest { spec: Some(spec) })
        .await?
        .into_inner())
}

/// Client-actor latencies: (action → step, action → next observation).
async fn client_steps(ch: &AuthChannel, n: usize) -> Result<(Vec<f64>, Vec<f64>)> {
    let mut c = OrchestratorClient::new(ch.clone());
    let (mut steps, mut cycles) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut seed = 0;
    while steps.len() < n {
        seed += 1;
        let trial = start(&mut c, shared(&client(), seed)).await?;
        let (tx, rx) = mpsc::channel(4);
        tx.send(JoinTrialRequest {
            kind: Some(join_trial_request::Kind::Join(v1::Join {
                trial_id: trial.id,
                name: "bench".into(),
            })),
        })
        .await?;
        let mut frames = c.join_trial(ReceiverStream::new(rx)).await?.into_inner();
        let mut sent: Option<Instant> = None;
        while let Some(frame) = frames.next().await {
            match frame?.kind {
                Some(join_trial_response::Kind::Observation(o)) => {
                    if let Some(t) = sent {
                        cycles.push(t.elapsed().as_secs_f64() * 1e6);
                    }
                    // Cycle through the four directions.
                    let action = (o.step % 4) as i32 + 1;
                    sent = Some(Instant::now());
                    tx.send(JoinTrialRequest {
                        kind: Some(join_trial_request::Kind::Action(v1::HumanActionFrame {
                            step: o.step,
                            action,
                        })),
                    })
                    .await?;
                }
                Some(join_trial_response::Kind::Step(_)) => {
                    if let Some(t) = sent {
                        steps.push(t.elapsed().as_secs_f64() * 1e6);
                    }
                }
                Some(join_trial_response::Kind::Ended(_)) => break,
                Some(join_trial_response::Kind::Error(e)) => bail!("error frame: {}", e.message),
                Some(join_trial_response::Kind::Assist(_)) | None => {}
            }
        }
    }
    Ok((steps, cycles))
}

/// Runs a trial and returns its steps' times (µs).
async fn watched(ch: &AuthChannel, spec: v1::TrialSpec) -> Result<Vec<i64>> {
    let mut c = OrchestratorClient::new(ch.clone());
    let trial = start(&mut c, spec).await?;
    let mut events = c
        .watch_trial(WatchTrialRequest { id: trial.id })
        .await?
        .into_inner();
    let mut times = Vec::new();
    while let Some(e) = events.next().await {
        match e?.kind {
            Some(trial_event::Kind::Step(s)) => {
                times.push(s.time.as_ref().map_or(0, tandem_wire::micros_of_timestamp));
            }
            Some(trial_event::Kind::Ended(_)) => break,
            Some(trial_event::Kind::Durable(_)) | None => {}
        }
    }
    Ok(times)
}

async fn simulated_steps(ch: &AuthChannel, human: &str, trials: u64) -> Result<Vec<f64>> {
    let mut out = Vec::new();
    for seed in 0..trials {
        let times = watched(ch, shared(&simulated(human), seed)).await?;
        out.extend(times.windows(2).map(|w| (w[1] - w[0]) as f64));
    }
    Ok(out)
}

/// Steps per second and trials over `concurrent` trials at a time, spread
/// over the orchestrators of `chs`.
/// What a throughput run did.
struct Flow {
    steps: usize,
    trials: usize,
    seconds: f64,
}

impl Flow {
    fn steps_per_s(&self) -> f64 {
        self.steps as f64 / self.seconds
    }
}

async fn throughput(
    chs: &[AuthChannel],
    human: &str,
    concurrent: usize,
    seconds: f64,
) -> Result<Flow> {
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let began = Instant::now();
    let mut workers = Vec::new();
    for w in 0..concurrent {
        let (ch, human) = (chs[w % chs.len()].clone(), human.to_owned());
        workers.push(tokio::spawn(async move {
            let (mut steps, mut trials) = (0usize, 0usize);
            let mut seed = w as u64 * 1_000_000;
            while Instant::now() < deadline {
                seed += 1;
                steps += watched(&ch, shared(&simulated(&human), seed)).await?.len();
                trials += 1;
            }
            Ok::<_, anyhow::Error>((steps, trials))
        }));
    }
    let (mut steps, mut trials) = (0, 0);
    for w in workers {
        let (s, t) = w.await??;
        steps += s;
        trials += t;
    }
    Ok(Flow {
        steps,
        trials,
        seconds: began.elapsed().as_secs_f64(),
    })
}

/// The CPU time process `pid` has used, all its threads, user and system
/// (`/proc/PID/stat`, in the kernel's ABI ticks of 1/100 s).
fn cpu_seconds(pid: u32) -> Result<f64> {
    cpu_of_stat(&std::fs::read_to_string(format!("/proc/{pid}/stat"))?)
}

/// [`cpu_seconds`] of a `/proc/PID/stat` line.
fn cpu_of_stat(stat: &str) -> Result<f64> {
    // The command name, in parentheses, may hold spaces and parentheses:
    // fields count from after its last `)` (utime and stime are the 14th
    // and 15th).
    let after_name = stat.rsplit_once(')').context("no command name")?.1;
    let mut fields = after_name.split_whitespace().skip(11);
    let mut ticks = || -> Result<f64> { Ok(fields.next().context("short stat")?.parse()?) };
    let (user, system) = (ticks()?, ticks()?);
    Ok((user + system) / 100.0)
}

async fn idle_memory(ch: &AuthChannel, pid: u32, n: usize) -> Result<f64> {
    let mut c = OrchestratorClient::new(ch.clone());
    tokio::time::sleep(Duration::from_millis(500)).await;
    let before = rss_kb(pid)?;
    let mut ids = Vec::with_capacity(n);
    for seed in 0..n {
        ids.push(start(&mut c, shared(&client(), seed as u64)).await?.id);
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let after = rss_kb(pid)?;
    for id in ids {
        c.terminate_trial(TerminateTrialRequest { id }).await?;
    }
    Ok((after - before) / 1024.0)
}

/// Runs the benchmark: the floor with `--floor`, on SQLite, then on
/// `--datastore` if given.
pub async fn run(args: &PlatformBenchArgs) -> Result<()> {
    let floor = if args.floor {
        Some(floor::measure(args.concurrent, args.seconds, args.steps).await?)
    } else {
        None
    };
    let mut reports = vec![measure(args, None).await?];
    if let Some(url) = &args.datastore {
        let mut other = measure(args, Some(url)).await?;
        other.throughput_vs_sqlite =
            Some(other.throughput_steps_per_s / reports[0].throughput_steps_per_s);
        reports.push(other);
    }
    if let Some(floor) = floor {
        for report in &mut reports {
            report.vs_floor = Some(Ratios::of(
                &floor,
                report.throughput_steps_per_s,
                &report.client_step,
            ));
            report.floor = Some(floor.clone());
        }
    }
    if args.json {
        match reports.as_slice() {
            [only] => println!("{}", serde_json::to_string(only)?),
            all => println!("{}", serde_json::to_string(all)?),
        }
        return Ok(());
    }
    for report in &reports {
        let p = |name: &str, q: &Percentiles| {
            println!(
                "{name:<16} p50 {:>7.0} µs  p99 {:>7.0} µs  mean {:>7.0} µs  ({} samples)",
                q.p50_us, q.p99_us, q.mean_us, q.samples
            );
        };
        println!("datastore        {}", report.datastore);
        p("client step", &report.client_step);
        p("cycle", &report.cycle);
        p("simulated step", &report.simulated_step);
        println!(
            "throughput       {:.0} steps/s over {} concurrent trials, {} humans ({} trials), {:.0} µs of server CPU a step",
            report.throughput_steps_per_s,
            args.concurrent,
            args.human,
            report.throughput_trials,
            report.server_cpu_us_per_step
        );
        println!(
            "idle trials      {} open trials: +{:.1} MB RSS",
            report.idle_trials, report.idle_rss_growth_mb
        );
        if let Some(share) = report.throughput_vs_sqlite {
            println!(
                "                 {:.1} % of SQLite's throughput",
                share * 100.0
            );
        }
        if let (Some(floor), Some(ratio)) = (&report.floor, &report.vs_floor) {
            println!(
                "floor            echo {:.0} unary calls/s, ping-pong p50 {:.0} µs, p99 {:.0} µs",
                floor.unary_calls_per_s, floor.ping_pong.p50_us, floor.ping_pong.p99_us
            );
            println!(
                "vs the floor     throughput {:.2}×, client step p50 {:.2}×, p99 {:.2}×",
                ratio.throughput, ratio.client_step_p50, ratio.client_step_p99
            );
        }
        for r in &report.replicas {
            println!(
                "  {} orchestrator{}  {:.0} steps/s ({} trials)",
                r.orchestrators,
                if r.orchestrators == 1 { " " } else { "s" },
                r.throughput_steps_per_s,
                r.throughput_trials
            );
        }
        println!("machine          {}", report.machine);
    }
    Ok(())
}

/// Every figure against one `tandem up` (on `datastore`, or SQLite).
async fn measure(args: &PlatformBenchArgs, datastore: Option<&str>) -> Result<Report> {
    let server = start_server(datastore)?;
    let ch = channel(&server.addr, &Bearer::default())?;
    // One trial opens the connections and the datastore; the idle figure
    // comes first, before the other runs grow the allocator's pools.
    simulated_steps(&ch, &args.human, 1).await?;
    let growth = idle_memory(&ch, server.child.id(), args.idle).await?;
    client_steps(&ch, 200).await?;
    let (steps, cycles) = client_steps(&ch, args.steps).await?;
    let simulated = simulated_steps(&ch, &args.human, 30).await?;
    let cpu_before = cpu_seconds(server.child.id())?;
    let flow = throughput(
        std::slice::from_ref(&ch),
        &args.human,
        args.concurrent,
        args.seconds,
    )
    .await?;
    let cpu = cpu_seconds(server.child.id())? - cpu_before;
    let mut replicas = Vec::new();
    if let Some(url) = datastore {
        for &n in &args.orchestrators {
            replicas.push(scaling(args, url, &server.addr, n).await?);
        }
    }
    Ok(Report {
        datastore: datastore
            .and_then(|url| url.split_once(':'))
            .map_or("sqlite", |(scheme, _)| scheme)
            .to_owned(),
        client_step: percentiles(steps),
        cycle: percentiles(cycles),
        simulated_step: percentiles(simulated),
        throughput_steps_per_s: flow.steps_per_s(),
        throughput_trials: flow.trials,
        server_cpu_us_per_step: cpu * 1e6 / flow.steps as f64,
        human: args.human.clone(),
        idle_trials: args.idle,
        idle_rss_growth_mb: growth,
        replicas,
        floor: None,
        vs_floor: None,
        throughput_vs_sqlite: None,
        machine: crate::machine::cpu_and_cores(),
    })
}

/// The throughput with `n` orchestrator replicas on `url`.
async fn scaling(args: &PlatformBenchArgs, url: &str, peers: &str, n: usize) -> Result<Scaling> {
    if n == 0 {
        bail!("--orchestrators: at least 1");
    }
    let replicas = (0..n)
        .map(|k| start_replica(&format!("bench-{n}-{k}"), url, peers))
        .collect::<Result<Vec<_>>>()?;
    let chs = replicas
        .iter()
        .map(|r| channel(&r.addr, &Bearer::default()))
        .collect::<Result<Vec<_>>>()?;
    // Each replica opens its connections, and loads the surrogate from the
    // registry, before the clock starts.
    for ch in &chs {
        let mut tries = 0;
        while let Err(e) = simulated_steps(ch, &args.human, 1).await {
            tries += 1;
            if tries == 100 {
                return Err(e.context("a replica that never got ready"));
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
    let flow = throughput(&chs, &args.human, args.concurrent, args.seconds).await?;
    Ok(Scaling {
        orchestrators: n,
        throughput_steps_per_s: flow.steps_per_s(),
        throughput_trials: flow.trials,
    })
}

#[cfg(test)]
mod tests;
