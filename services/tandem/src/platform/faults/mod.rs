//! `tandem bench faults`: a fault suite in Jepsen's shape, on this
//! machine's loopback. Orchestrators run as child processes on a
//! PostgreSQL datastore (replicas, each behind its own TCP proxy) or on a
//! SQLite file (the sole orchestrator); clients play recorded client-actor
//! trials and watch recorded trials of simulated humans, each keeping a log
//! of what it was told; a nemesis injects faults on a seeded schedule
//! (`nemesis`). At the end every orchestrator is stopped and the checker
//! (`checker`) reads the datastore and the logs and counts anomalies. The
//! command fails when there is any.
//!
//! The peers the orchestrators need (agent, encoder, registry) come from a
//! `tandem up` of their own, which the nemesis leaves alone.

mod checker;
mod clients;
mod nemesis;
mod proxy;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use serde::Serialize;
use tandem_serve::channel;
use tandem_serving::auth::Bearer;
use tokio_util::sync::CancellationToken;

use self::checker::Anomalies;
use self::nemesis::{Injected, Nemesis, Slot};
use self::proxy::Proxy;
use super::bench::start_server;
use super::scratch::ScratchDatabase;

/// How long clients have to finish their trials once the nemesis stops.
const CLIENTS_FINISH: Duration = Duration::from_secs(120);

/// The datastore under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// Replicas on one PostgreSQL database, each behind a proxy.
    Postgres,
    /// The sole orchestrator on a SQLite file.
    Sqlite,
}

/// Arguments of `tandem bench faults`.
#[derive(Debug, Args)]
pub struct FaultsArgs {
    /// The datastore under test.
    #[arg(long, value_enum, default_value_t = Backend::Postgres)]
    datastore: Backend,
    /// The PostgreSQL server: a fresh database is made on it for the run
    /// (and dropped after a clean one).
    #[arg(
        long,
        env = "TANDEM_TEST_POSTGRES_URL",
        default_value = "postgres://postgres@127.0.0.1:5432/postgres"
    )]
    postgres: String,
    /// Orchestrator replicas (PostgreSQL; SQLite has one).
    #[arg(long, default_value_t = 3)]
    replicas: usize,
    /// The schedule's seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Minutes of nemesis.
    #[arg(long, default_value_t = 1.0)]
    minutes: f64,
    /// Clients playing client-actor trials at once.
    #[arg(long, default_value_t = 4)]
    clients: usize,
    /// Trials of simulated humans running (and watched) at once.
    #[arg(long, default_value_t = 4)]
    simulated: usize,
    /// The replicas' lease (seconds); pauses and cuts run up to 2.5 times
    /// it.
    #[arg(long, default_value_t = 2.0)]
    lease_seconds: f64,
    /// Where the orchestrators' logs, the nemesis's journal and the SQLite
    /// file go (kept); by default a temporary directory, kept only when
    /// anomalies are found.
    #[arg(long)]
    work: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct Report {
    datastore: Backend,
    orchestrators: usize,
    seed: u64,
    minutes: f64,
    lease_seconds: f64,
    client_actors: usize,
    simulated: usize,
    faults: Injected,
    trials_started: usize,
    steps_streamed: u64,
    steps_acknowledged_durable: u64,
    ends_seen: usize,
    streams_broken: BTreeMap<String, u64>,
    starts_refused: BTreeMap<String, u64>,
    trials_stored: usize,
    steps_stored: u64,
    outcomes: BTreeMap<String, u64>,
    killed_at_stop: Vec<String>,
    anomalies: Anomalies,
    anomalies_total: u64,
    work: Option<PathBuf>,
    machine: String,
}

/// `url` through a proxy on `port`, in the clear.
fn through(url: &url::Url, port: u16) -> Result<String> {
    let mut url = url.clone();
    url.set_host(Some("127.0.0.1"))?;
    url.set_port(Some(port))
        .map_err(|()| anyhow::anyhow!("a URL without a port"))?;
    url.query_pairs_mut().append_pair("sslmode", "disable");
    Ok(url.into())
}

/// The address of `url`'s server.
async fn upstream(url: &url::Url) -> Result<std::net::SocketAddr> {
    let host = url.host_str().unwrap_or("127.0.0.1");
    let port = url.port().unwrap_or(5432);
    tokio::net::lookup_host((host, port))
        .await?
        .next()
        .with_context(|| format!("{host}:{port} resolves to nothing"))
}

/// How many orchestrators `args` ask for, once the arguments are checked.
fn orchestrators(args: &FaultsArgs) -> Result<usize> {
    if !(args.minutes.is_finite() && args.minutes > 0.0) {
        bail!("--minutes must be positive");
    }
    if !(args.lease_seconds.is_finite() && args.lease_seconds >= 0.5) {
        bail!("--lease-seconds: at least 0.5");
    }
    if args.clients + args.simulated == 0 {
        bail!("--clients and --simulated: at least one client");
    }
    Ok(match args.datastore {
        Backend::Postgres if args.replicas == 0 => bail!("--replicas: at least 1"),
        Backend::Postgres => args.replicas,
        Backend::Sqlite => 1,
    })
}

/// The working directory: `--work`, or a temporary one (kept only when
/// something is found).
fn work_dir(args: &FaultsArgs) -> Result<(Option<tempfile::TempDir>, PathBuf)> {
    let temporary = match &args.work {
        Some(_) => None,
        None => Some(
            tempfile::Builder::new()
                .prefix("tandem-faults-")
                .tempdir()?,
        ),
    };
    let work = match (&args.work, &temporary) {
        (Some(w), _) => {
            std::fs::create_dir_all(w)?;
            w.clone()
        }
        (None, t) => t.as_ref().expect("a temporary directory").path().to_owned(),
    };
    Ok((temporary, work))
}

/// One slot per orchestrator, each started: on PostgreSQL each behind its
/// own proxy to cut, on SQLite the one file.
async fn slots(
    args: &FaultsArgs,
    database: Option<&ScratchDatabase>,
    peers: &str,
    work: &std::path::Path,
    orchestrators: usize,
) -> Result<Vec<Slot>> {
    let mut slots = Vec::with_capacity(orchestrators);
    for k in 0..orchestrators {
        let slot = match database {
            Some(db) => {
                let proxy = Proxy::start(upstream(db.url()).await?).await?;
                let url = through(db.url(), proxy.addr.port())?;
                let name = Some(format!("r{}", k + 1));
                Slot::new(name, url, Some(proxy), peers, args.lease_seconds, work)?
            }
            None => {
                let url = format!("sqlite://{}", work.join("faults.db").display());
                Slot::new(None, url, None, peers, args.lease_seconds, work)?
            }
        };
        slots.push(slot);
    }
    for slot in &mut slots {
        tokio::task::block_in_place(|| slot.start())?;
    }
    Ok(slots)
}

/// Every client (client actors first, then simulated), each playing on
/// the orchestrators of `slots` in turn until `stop`, into `log`.
fn spawn_clients(
    args: &FaultsArgs,
    slots: &[Slot],
    log: &Arc<Mutex<clients::Log>>,
    stop: &CancellationToken,
) -> Result<tokio::task::JoinSet<()>> {
    let channels = slots
        .iter()
        .map(|s| channel(&s.addr, &Bearer::default()))
        .collect::<Result<Vec<_>>>()?;
    let mut clients = tokio::task::JoinSet::new();
    for i in 0..args.clients + args.simulated {
        let seed = (args.seed << 32) + (i as u64) * 1_000_000;
        clients.spawn(clients::run(
            channels.clone(),
            i,
            i < args.clients,
            seed,
            Arc::clone(log),
            stop.clone(),
        ));
    }
    Ok(clients)
}

/// Waits for the clients to finish the trials they are in, the
/// orchestrators still supervised.
async fn finish_clients(
    clients: &mut tokio::task::JoinSet<()>,
    nemesis: &mut Nemesis,
) -> Result<()> {
    let settle = Instant::now() + CLIENTS_FINISH;
    while !clients.is_empty() {
        if Instant::now() > settle {
            bail!(
                "{} clients did not finish their trials within {CLIENTS_FINISH:?} of the nemesis stopping",
                clients.len()
            );
        }
        nemesis.hold(Duration::from_millis(500)).await?;
        while let Some(done) = clients.try_join_next() {
            done?;
        }
    }
    Ok(())
}

/// Keeps the work directory (a temporary one only when something was
/// `found`) and, when something was, the database, for a look; where the
/// work is kept.
async fn keep_if_found(
    found: bool,
    temporary: Option<tempfile::TempDir>,
    work: PathBuf,
    database: Option<ScratchDatabase>,
) -> Result<Option<PathBuf>> {
    let kept = match temporary {
        Some(t) if found => Some(t.keep()),
        Some(_) => None,
        None => Some(work),
    };
    if let Some(db) = database {
        if found {
            eprintln!("the database {} is kept for a look", db.name());
        } else {
            db.drop_it().await?;
        }
    }
    Ok(kept)
}

/// The client streams that broke, by gRPC code.
fn streams_broken(log: &clients::Log) -> BTreeMap<String, u64> {
    let mut streams_broken = BTreeMap::new();
    for t in log.trials.values() {
        if let Some(code) = &t.broke {
            *streams_broken.entry(code.clone()).or_default() += 1;
        }
    }
    streams_broken
}

/// Runs the suite.
pub async fn run(args: &FaultsArgs) -> Result<()> {
    let orchestrators = orchestrators(args)?;
    let (temporary, work) = work_dir(args)?;
    let peers = start_server(None)?;

    let database = match args.datastore {
        Backend::Postgres => Some(ScratchDatabase::create(&args.postgres, "tandem_faults").await?),
        Backend::Sqlite => None,
    };
    let slots = slots(args, database.as_ref(), &peers.addr, &work, orchestrators).await?;
    let log = Arc::new(Mutex::new(clients::Log::default()));
    let stop = CancellationToken::new();
    let mut clients = spawn_clients(args, &slots, &log, &stop)?;

    let admin = database
        .as_ref()
        .map(|d| (d.admin().clone(), d.name().to_owned()));
    let mut nemesis = Nemesis::new(slots, args.seed, args.lease_seconds, admin, &work)?;
    let deadline = Instant::now() + Duration::from_secs_f64(args.minutes * 60.0);
    nemesis.run(deadline).await?;

    // The clients finish the trials they are in (the orchestrators still
    // supervised), then every orchestrator is stopped.
    stop.cancel();
    finish_clients(&mut clients, &mut nemesis).await?;
    let killed_at_stop = tokio::task::block_in_place(|| nemesis.stop_all())?;
    for slot in &nemesis.slots {
        if let Some(p) = &slot.proxy {
            p.close();
        }
    }

    let direct = match &database {
        Some(db) => db.url().to_string(),
        None => format!("sqlite://{}", work.join("faults.db").display()),
    };
    let stored = checker::read(&direct).await?;
    let log = std::mem::take(&mut *log.lock().expect("log"));
    let anomalies = checker::check(&stored, &log);
    let (outcomes, steps_stored) = checker::outcomes(&stored);
    let total = anomalies.total();
    let kept = keep_if_found(total > 0, temporary, work, database).await?;
    let report = Report {
        datastore: args.datastore,
        orchestrators,
        seed: args.seed,
        minutes: args.minutes,
        lease_seconds: args.lease_seconds,
        client_actors: args.clients,
        simulated: args.simulated,
        faults: nemesis.injected.clone(),
        trials_started: log.trials.len(),
        steps_streamed: log.trials.values().map(|t| u64::from(t.streamed)).sum(),
        steps_acknowledged_durable: log.trials.values().map(|t| u64::from(t.durable)).sum(),
        ends_seen: log.trials.values().filter(|t| t.end.is_some()).count(),
        streams_broken: streams_broken(&log),
        starts_refused: log.refused_starts.clone(),
        trials_stored: stored.len(),
        steps_stored,
        outcomes,
        killed_at_stop,
        anomalies,
        anomalies_total: total,
        work: kept,
        machine: crate::machine::cpu_and_cores(),
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print(&report);
    }
    if total > 0 {
        bail!("{total} anomalies: {:?}", report.anomalies);
    }
    Ok(())
}

fn print(r: &Report) {
    let f = &r.faults;
    println!(
        "faults           {:?}, {} orchestrator(s), seed {}, {:.1} min, lease {} s",
        r.datastore, r.orchestrators, r.seed, r.minutes, r.lease_seconds
    );
    println!(
        "injected         {} kills, {} pauses ({} past the lease), {} cuts ({} past the lease), {} backend rounds ({} backends), {} exits restarted",
        f.kills,
        f.pauses,
        f.pauses_past_lease,
        f.cuts,
        f.cuts_past_lease,
        f.backend_rounds,
        f.backends_terminated,
        f.exits_restarted
    );
    println!(
        "clients          {} client actors, {} simulated: {} trials started, {} steps streamed, {} acknowledged durable, {} ends seen",
        r.client_actors,
        r.simulated,
        r.trials_started,
        r.steps_streamed,
        r.steps_acknowledged_durable,
        r.ends_seen
    );
    println!("streams broken   {:?}", r.streams_broken);
    println!("starts refused   {:?}", r.starts_refused);
    println!(
        "stored           {} trials, {} steps, {:?}",
        r.trials_stored, r.steps_stored, r.outcomes
    );
    let a = &r.anomalies;
    println!(
        "anomalies        {}: {} durable steps missing, {} gap steps, {} steps after the end, {} two ends, {} no end, {} two owners, {} ALREADY_EXISTS",
        r.anomalies_total,
        a.durable_steps_missing,
        a.gap_steps,
        a.steps_after_end,
        a.two_ends,
        a.no_end,
        a.two_owners,
        a.already_exists
    );
    if let Some(w) = &r.work {
        println!("work             {}", w.display());
    }
    println!("machine          {}", r.machine);
}
