//! The nemesis: the orchestrators under test as child processes it
//! supervises, and a seeded schedule of faults injected into them one after
//! another — SIGKILL (restarted after a while), SIGSTOP (continued after a
//! while, often past the lease), a cut of the proxy between one replica and
//! PostgreSQL, and the database's backends terminated. An orchestrator that
//! exits by itself (its lease was taken over while it stalled) is restarted
//! as a supervisor would, and counted.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rustix::process::{Pid, Signal, kill_process};
use serde::Serialize;

use super::proxy::Proxy;
use crate::platform::bench::announcement;

/// How often the supervisor looks for an orchestrator that exited.
const SUPERVISE_EVERY: Duration = Duration::from_millis(200);
/// How long an orchestrator has to announce itself after a (re)start.
const START_PATIENCE: Duration = Duration::from_secs(60);

/// One orchestrator under test: how it is started, on a port that stays
/// its own across restarts (so clients reconnect to it), and its process.
pub struct Slot {
    /// Its replica name (`None`: the sole orchestrator of the datastore).
    pub name: Option<String>,
    /// Where it listens (`127.0.0.1:PORT`).
    pub addr: String,
    /// Its way to PostgreSQL, when there is a proxy to cut.
    pub proxy: Option<Proxy>,
    datastore: String,
    cache: PathBuf,
    log: PathBuf,
    peers: String,
    lease_seconds: f64,
    child: Option<Child>,
}

impl Slot {
    /// A slot (not yet started); its stderr goes to `work/NAME.log`.
    pub fn new(
        name: Option<String>,
        datastore: String,
        proxy: Option<Proxy>,
        peers: &str,
        lease_seconds: f64,
        work: &Path,
    ) -> Result<Self> {
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let label = name.clone().unwrap_or_else(|| "sole".to_owned());
        let cache = work.join(format!("{label}-cache"));
        std::fs::create_dir_all(&cache)?;
        Ok(Self {
            name,
            addr: format!("127.0.0.1:{port}"),
            proxy,
            datastore,
            cache,
            log: work.join(format!("{label}.log")),
            peers: format!("http://{peers}"),
            lease_seconds,
            child: None,
        })
    }

    fn label(&self) -> &str {
        self.name.as_deref().unwrap_or("sole")
    }

    /// Starts the process and waits for it to announce itself; a start
    /// that fails (its port not yet free, its lease not yet dead) is tried
    /// again until [`START_PATIENCE`].
    pub fn start(&mut self) -> Result<()> {
        let began = Instant::now();
        loop {
            let log = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&self.log)?;
            let mut command = Command::new(std::env::current_exe()?);
            command
                .args(["orchestrator", "--listen", &self.addr])
                .args(["--agent", &self.peers, "--encoder", &self.peers])
                .args(["--registry", &self.peers, "--datastore", &self.datastore])
                .arg("--cache")
                .arg(&self.cache)
                .stdout(Stdio::piped())
                .stderr(log)
                // The log is a file: no colours in it.
                .env("NO_COLOR", "1");
            if let Some(name) = &self.name {
                command
                    .args(["--replica", name, "--lease-seconds"])
                    .arg(self.lease_seconds.to_string());
            }
            let mut child = command.spawn().context("starting tandem orchestrator")?;
            match announcement(&mut child) {
                Ok(_) => {
                    self.child = Some(child);
                    return Ok(());
                }
                Err(e) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    if began.elapsed() > START_PATIENCE {
                        return Err(e.context(format!(
                            "{} did not start within {START_PATIENCE:?} (see {})",
                            self.label(),
                            self.log.display()
                        )));
                    }
                    std::thread::sleep(Duration::from_millis(250));
                }
            }
        }
    }

    fn signal(&self, signal: Signal) -> Result<()> {
        let child = self.child.as_ref().context("not running")?;
        let pid = Pid::from_raw(i32::try_from(child.id())?).context("pid 0")?;
        kill_process(pid, signal).with_context(|| format!("signalling {}", self.label()))?;
        Ok(())
    }

    /// SIGKILL, and the process reaped.
    fn kill(&mut self) -> Result<()> {
        if let Some(mut child) = self.child.take() {
            child.kill()?;
            child.wait()?;
        }
        Ok(())
    }

    /// Whether its process exited by itself (it is then reaped).
    fn exited(&mut self) -> Result<bool> {
        let Some(child) = self.child.as_mut() else {
            return Ok(false);
        };
        if child.try_wait()?.is_some() {
            self.child = None;
            return Ok(true);
        }
        Ok(false)
    }

    /// Stops it with SIGTERM (it ends its trials and gives its lease up)
    /// and waits for its exit; `false` when it had to be killed.
    pub fn terminate(&mut self, patience: Duration) -> Result<bool> {
        let Some(child) = self.child.as_mut() else {
            return Ok(true);
        };
        if child.try_wait()?.is_some() {
            self.child = None;
            return Ok(true);
        }
        self.signal(Signal::TERM)?;
        let began = Instant::now();
        while began.elapsed() < patience {
            if self.exited()? {
                return Ok(true);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        self.kill()?;
        Ok(false)
    }
}

impl Drop for Slot {
    fn drop(&mut self) {
        let _ = self.kill();
    }
}

/// The faults a run injected, by kind.
#[derive(Debug, Default, Clone, Serialize)]
pub struct Injected {
    /// Orchestrators SIGKILLed (and restarted).
    pub kills: u64,
    /// Orchestrators SIGSTOPped, then continued.
    pub pauses: u64,
    /// Of those, the pauses longer than the lease.
    pub pauses_past_lease: u64,
    /// Proxy cuts between a replica and PostgreSQL.
    pub cuts: u64,
    /// Of those, the cuts longer than the lease.
    pub cuts_past_lease: u64,
    /// Rounds of terminating the database's backends.
    pub backend_rounds: u64,
    /// Backends terminated in all.
    pub backends_terminated: u64,
    /// Orchestrators that exited by themselves (a lease lost) and were
    /// restarted.
    pub exits_restarted: u64,
}

#[derive(Debug, Clone, Copy)]
enum Fault {
    Kill,
    Pause,
    Cut,
    Backends,
}

/// The schedule and the processes it works on.
pub struct Nemesis {
    /// The orchestrators.
    pub slots: Vec<Slot>,
    rng: ChaCha8Rng,
    lease: f64,
    /// The PostgreSQL admin pool and the database's name, for backends.
    postgres: Option<(sqlx::AnyPool, String)>,
    /// What was injected so far.
    pub injected: Injected,
    /// The slot whose proxy is cut now: not restarted until restored (it
    /// could not reach the database).
    cut: Option<usize>,
    journal: std::fs::File,
}

impl Nemesis {
    /// A nemesis seeded with `seed` over `slots` (started); `postgres`
    /// when the datastore is PostgreSQL; its journal in `work`.
    pub fn new(
        slots: Vec<Slot>,
        seed: u64,
        lease: f64,
        postgres: Option<(sqlx::AnyPool, String)>,
        work: &Path,
    ) -> Result<Self> {
        Ok(Self {
            slots,
            rng: ChaCha8Rng::seed_from_u64(seed),
            lease,
            postgres,
            injected: Injected::default(),
            cut: None,
            journal: std::fs::File::create(work.join("nemesis.log"))?,
        })
    }

    /// Injects faults until `deadline`, then leaves everything running:
    /// every process continued, every proxy restored.
    pub async fn run(&mut self, deadline: Instant) -> Result<()> {
        let began = Instant::now();
        while Instant::now() < deadline {
            let gap = self.rng.random_range(0.5..2.5);
            self.hold(Duration::from_secs_f64(gap)).await?;
            let fault = self.pick();
            let target = self.rng.random_range(0..self.slots.len());
            let longest = if self.postgres.is_some() {
                2.5 * self.lease
            } else {
                5.0
            };
            let length = self.rng.random_range(0.3..longest);
            writeln!(
                self.journal,
                "{:>8.2}s {fault:?} {} {length:.2}s",
                began.elapsed().as_secs_f64(),
                self.slots[target].label()
            )?;
            self.inject(fault, target, length).await?;
        }
        Ok(())
    }

    fn pick(&mut self) -> Fault {
        if self.postgres.is_none() {
            return if self.rng.random_bool(0.5) {
                Fault::Kill
            } else {
                Fault::Pause
            };
        }
        match self.rng.random_range(0..4) {
            0 => Fault::Kill,
            1 => Fault::Pause,
            2 => Fault::Cut,
            _ => Fault::Backends,
        }
    }

    async fn inject(&mut self, fault: Fault, target: usize, length: f64) -> Result<()> {
        // Only replicas have a lease anyone else could take over.
        let past_lease = u64::from(self.postgres.is_some() && length > self.lease);
        match fault {
            Fault::Kill => {
                self.slots[target].kill()?;
                self.injected.kills += 1;
                tokio::time::sleep(Duration::from_secs_f64(length.min(2.0))).await;
                self.restart(target)?;
            }
            Fault::Pause => {
                self.slots[target].signal(Signal::STOP)?;
                self.injected.pauses += 1;
                self.injected.pauses_past_lease += past_lease;
                tokio::time::sleep(Duration::from_secs_f64(length)).await;
                self.slots[target].signal(Signal::CONT)?;
            }
            Fault::Cut => {
                let proxy = self.slots[target].proxy.clone().context("no proxy")?;
                proxy.cut();
                self.cut = Some(target);
                self.injected.cuts += 1;
                self.injected.cuts_past_lease += past_lease;
                // The others go on meanwhile (and may take its trials over).
                self.hold(Duration::from_secs_f64(length)).await?;
                proxy.restore();
                self.cut = None;
            }
            Fault::Backends => {
                let (admin, database) = self.postgres.as_ref().context("no PostgreSQL")?;
                let killed: Vec<bool> = sqlx::query_scalar(
                    "SELECT pg_terminate_backend(pid) FROM pg_stat_activity \
                     WHERE datname = $1 AND pid <> pg_backend_pid()",
                )
                .bind(database)
                .fetch_all(admin)
                .await?;
                self.injected.backend_rounds += 1;
                self.injected.backends_terminated += killed.iter().filter(|k| **k).count() as u64;
            }
        }
        Ok(())
    }

    /// Waits `length`, restarting any orchestrator that exited by itself.
    pub async fn hold(&mut self, length: Duration) -> Result<()> {
        let until = Instant::now() + length;
        loop {
            for k in 0..self.slots.len() {
                if self.cut != Some(k) && self.slots[k].exited()? {
                    self.injected.exits_restarted += 1;
                    writeln!(
                        self.journal,
                        "  {} exited; restarted",
                        self.slots[k].label()
                    )?;
                    self.restart(k)?;
                }
            }
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(());
            }
            tokio::time::sleep(left.min(SUPERVISE_EVERY)).await;
        }
    }

    fn restart(&mut self, k: usize) -> Result<()> {
        // Starting waits on the child's first line: off the async threads.
        tokio::task::block_in_place(|| self.slots[k].start())
    }

    /// Stops every orchestrator with SIGTERM; the names of those that had
    /// to be killed.
    pub fn stop_all(&mut self) -> Result<Vec<String>> {
        let mut killed = Vec::new();
        for slot in &mut self.slots {
            if !slot.terminate(Duration::from_secs(30))? {
                killed.push(slot.label().to_owned());
            }
        }
        Ok(killed)
    }
}
