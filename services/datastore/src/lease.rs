//! Who owns which trials: every orchestrator on a datastore holds a lease,
//! and its writes are fenced by the lease's epoch.
//!
//! The rule, in the shape of etcd's leases with fencing tokens:
//! - **One lease a name.** The sole orchestrator of a datastore (no
//!   `--replica`) holds it under the empty name and needs every other lease
//!   gone; a replica holds it under its name and needs no live sole holder
//!   and no live holder of its own name. A second orchestrator that cannot
//!   have its lease refuses to start and names the holder.
//! - **A lease is dead** when it ran out unrenewed, or at once when its
//!   holder is a process on this machine that no longer exists (as
//!   PostgreSQL's own `postmaster.pid` is checked). A holder on another
//!   machine is waited for until its lease runs out; one that renews in the
//!   meantime is alive.
//! - **Taking a lease** draws a new epoch from one counter (the first
//!   statement of the transaction, which also serialises concurrent claims)
//!   and, in the same transaction, removes the dead leases and ends their
//!   open trials as interrupted.
//! - **Fencing.** Every recording transaction of a holder first checks that
//!   its lease row still has its epoch (on PostgreSQL a `FOR SHARE` lock, so
//!   a takeover waits for a write in flight; on SQLite the write lock). A
//!   holder whose lease was taken over is refused by the database itself,
//!   and learns it ([`Lease::lost`]); so is its renewal. Ending another
//!   holder's trials is a fenced write too: it happens in the transaction
//!   that renews the sweeper's own lease.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Duration;

use sqlx::Row;
use sqlx::any::AnyRow;
use tokio_util::sync::CancellationToken;

use super::error::DatastoreError;
use super::fence::{Fence, SOLE};
use super::interrupt::interrupt_on;
use super::store::Datastore;
use super::wire::now_us;

/// How long a recording batch's id is kept to recognise its retry.
const KEEP_BATCH_IDS_US: i64 = 3_600_000_000;

/// What an orchestrator asks for.
#[derive(Debug, Clone)]
pub struct Claim {
    /// A replica's name; `None` for the sole orchestrator of the datastore.
    pub name: Option<String>,
    /// Where the other orchestrators reach it (empty for the sole one).
    pub address: String,
    /// How long the lease holds unrenewed.
    pub lease: Duration,
}

/// The process that holds (or asks for) a lease.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Holder {
    host: String,
    pid: u32,
}

impl Holder {
    /// This process: the machine's name and, on Linux, its pid namespace
    /// (`nodename#pid:[…]`), so that a container restarted under the same
    /// host name (a StatefulSet's pod; pid 1 in both) is not taken for the
    /// one before it.
    fn this_process() -> Self {
        let name = rustix::system::uname()
            .nodename()
            .to_string_lossy()
            .into_owned();
        let host = match std::fs::read_link("/proc/self/ns/pid") {
            Ok(ns) => format!("{name}#{}", ns.display()),
            Err(_) => name,
        };
        Self {
            host,
            pid: std::process::id(),
        }
    }

    /// The machine's name, as a person knows it.
    fn machine(&self) -> &str {
        self.host.split('#').next().unwrap_or_default()
    }

    /// Whether it is a process on this machine (and pid namespace) that
    /// still runs; `None` for one elsewhere, or one that does not say.
    fn runs_here(&self, here: &Holder) -> Option<bool> {
        if self.host != here.host {
            return None;
        }
        let pid = rustix::process::Pid::from_raw(i32::try_from(self.pid).ok()?)?;
        // EPERM: it runs, as another user.
        Some(
            !matches!(rustix::process::test_kill_process(pid), Err(e) if e == rustix::io::Errno::SRCH),
        )
    }
}

/// A lease row.
#[derive(Debug, Clone)]
struct LeaseRow {
    name: String,
    address: String,
    lease_until_us: i64,
    holder: Holder,
}

impl LeaseRow {
    fn from(row: &AnyRow) -> Result<Self, DatastoreError> {
        let pid: i64 = row.try_get("pid")?;
        Ok(Self {
            name: row.try_get("name")?,
            address: row.try_get("address")?,
            lease_until_us: row.try_get("lease_until_us")?,
            holder: Holder {
                host: row.try_get("host")?,
                pid: u32::try_from(pid).unwrap_or(0),
            },
        })
    }

    fn dead(&self, now_us: i64, here: &Holder) -> bool {
        self.lease_until_us <= now_us || self.holder.runs_here(here) == Some(false)
    }

    fn describe(&self, now_us: i64) -> String {
        let who = if self.name == SOLE {
            "the sole orchestrator of this datastore".to_owned()
        } else {
            format!("replica {:?} at {}", self.name, self.address)
        };
        let until = (self.lease_until_us - now_us).max(0) / 1000;
        format!(
            "{who} (pid {} on {}; its lease runs {until} ms more unless renewed)",
            self.holder.pid,
            self.holder.machine()
        )
    }
}

/// Whether trial `id` belongs to lease `name` (ids without an owner's
/// name are the sole orchestrator's).
fn owned_by(id: &str, name: &str) -> bool {
    match id.split_once('.') {
        Some((owner, _)) => owner == name,
        None => name == SOLE,
    }
}

/// Every lease row, read in `conn`'s transaction.
async fn leases(conn: &mut sqlx::AnyConnection) -> Result<Vec<LeaseRow>, DatastoreError> {
    sqlx::query("SELECT name, address, lease_until_us, host, pid FROM replicas")
        .fetch_all(&mut *conn)
        .await?
        .iter()
        .map(LeaseRow::from)
        .collect()
}

/// Ends as interrupted, at `now` and under `epoch` (the ender's), the open
/// trials `orphaned` says nobody alive holds, in `conn`'s transaction;
/// returns them.
async fn end_orphans(
    conn: &mut sqlx::AnyConnection,
    now: i64,
    epoch: i64,
    orphaned: impl Fn(&str) -> bool,
) -> Result<Vec<String>, DatastoreError> {
    let open: Vec<String> = sqlx::query_scalar("SELECT id FROM trials WHERE ended_us IS NULL")
        .fetch_all(&mut *conn)
        .await?;
    let orphans: Vec<String> = open.into_iter().filter(|id| orphaned(id)).collect();
    interrupt_on(conn, &orphans, now, epoch).await?;
    Ok(orphans)
}

fn micros(d: Duration) -> i64 {
    i64::try_from(d.as_micros()).unwrap_or(i64::MAX)
}

/// This orchestrator's lease, held until it is released or lost.
#[derive(Debug, Clone)]
pub struct Lease {
    /// The datastore, every recording write fenced by this lease.
    store: Datastore,
    fence: Arc<Fence>,
    duration: Duration,
}

impl Datastore {
    /// Takes the lease `claim` asks for: removes the dead leases and ends
    /// the open trials nobody alive holds as interrupted, in one
    /// transaction. Waits while the only holders in the way are on other
    /// machines whose lease may run out.
    ///
    /// # Errors
    /// [`DatastoreError::Held`] naming the live holder, or the database's.
    pub async fn claim(&self, claim: &Claim) -> Result<(Lease, Vec<String>), DatastoreError> {
        let here = Holder::this_process();
        let name = claim.name.as_deref().unwrap_or(SOLE);
        let mut seen: HashMap<String, i64> = HashMap::new();
        loop {
            let mut tx = self.pool().begin().await?;
            // Serialises claims: a second waits here for the first's commit.
            let epoch: i64 = sqlx::query_scalar(
                "UPDATE lease_epochs SET epoch = epoch + 1 WHERE id = 1 RETURNING epoch",
            )
            .fetch_one(&mut *tx)
            .await?;
            let now = now_us();
            let (dead, live): (Vec<LeaseRow>, Vec<LeaseRow>) = leases(&mut tx)
                .await?
                .into_iter()
                .partition(|r| r.dead(now, &here));
            let blocking: Vec<&LeaseRow> = live
                .iter()
                .filter(|r| name == SOLE || r.name == SOLE || r.name == name)
                .collect();
            if blocking.is_empty() {
                for row in &dead {
                    sqlx::query("DELETE FROM replicas WHERE name = $1")
                        .bind(&row.name)
                        .execute(&mut *tx)
                        .await?;
                }
                let orphans = end_orphans(&mut tx, now, epoch, |id| {
                    !live.iter().any(|r| owned_by(id, &r.name))
                })
                .await?;
                sqlx::query(
                    "INSERT INTO replicas (name, address, lease_until_us, epoch, host, pid) \
                     VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (name) DO UPDATE SET \
                     address = excluded.address, lease_until_us = excluded.lease_until_us, \
                     epoch = excluded.epoch, host = excluded.host, pid = excluded.pid",
                )
                .bind(name)
                .bind(&claim.address)
                .bind(now + micros(claim.lease))
                .bind(epoch)
                .bind(&here.host)
                .bind(i64::from(here.pid))
                .execute(&mut *tx)
                .await?;
                tx.commit().await?;
                if !dead.is_empty() {
                    tracing::info!(
                        leases = ?dead.iter().map(|r| r.describe(now)).collect::<Vec<_>>(),
                        "took over the leases of stopped orchestrators"
                    );
                }
                let fence = Arc::new(Fence {
                    name: name.to_owned(),
                    epoch,
                    lost: CancellationToken::new(),
                });
                let lease = Lease {
                    store: self.fenced(Arc::clone(&fence)),
                    fence,
                    duration: claim.lease,
                };
                return Ok((lease, orphans));
            }
            drop(tx);
            let wait = wait_or_refuse(&blocking, &mut seen, &here, now)?;
            tokio::time::sleep(wait).await;
        }
    }
}

/// Whether a claim blocked by `blocking` waits (how long) or is refused: a
/// holder here runs, and one that renewed since the last look (`seen`) is
/// alive; otherwise the claim waits for their leases to run out.
///
/// # Errors
/// [`DatastoreError::Held`], naming the holders.
fn wait_or_refuse(
    blocking: &[&LeaseRow],
    seen: &mut HashMap<String, i64>,
    here: &Holder,
    now: i64,
) -> Result<Duration, DatastoreError> {
    let alive = blocking.iter().any(|r| {
        r.holder.runs_here(here) == Some(true)
            || seen.get(&r.name).is_some_and(|&u| r.lease_until_us > u)
    });
    let described = blocking
        .iter()
        .map(|r| r.describe(now))
        .collect::<Vec<_>>()
        .join("; ");
    if alive {
        return Err(DatastoreError::Held(format!(
            "the datastore is held by {described}: stop it first, or run several orchestrators as replicas (--replica NAME, on PostgreSQL)"
        )));
    }
    tracing::info!(holders = %described, "waiting for the lease of an orchestrator on another machine to run out");
    for r in blocking {
        seen.insert(r.name.clone(), r.lease_until_us);
    }
    let until = blocking
        .iter()
        .map(|r| r.lease_until_us)
        .max()
        .unwrap_or(now);
    Ok(Duration::from_micros(
        u64::try_from(until - now).unwrap_or(0) + 100_000,
    ))
}

impl Lease {
    /// The datastore, every recording write fenced by this lease.
    pub fn store(&self) -> &Datastore {
        &self.store
    }

    /// The lease's epoch.
    pub fn epoch(&self) -> i64 {
        self.fence.epoch
    }

    /// Cancelled once the lease is known lost (a renewal or a write was
    /// refused because another orchestrator took it over).
    pub fn lost(&self) -> CancellationToken {
        self.fence.lost.clone()
    }

    /// Renews the lease and, in the same (fenced) transaction, removes the
    /// dead leases of others and ends their open trials as interrupted;
    /// prunes old batch ids. Returns the trials it ended.
    ///
    /// # Errors
    /// [`DatastoreError::Fenced`] when the lease was taken over (it is then
    /// [`Lease::lost`]), or the database's.
    pub async fn keep(&self) -> Result<Vec<String>, DatastoreError> {
        let here = Holder::this_process();
        let mut tx = self.store.pool().begin().await?;
        let now = now_us();
        let renewed =
            sqlx::query("UPDATE replicas SET lease_until_us = $1 WHERE name = $2 AND epoch = $3")
                .bind(now + micros(self.duration))
                .bind(&self.fence.name)
                .bind(self.fence.epoch)
                .execute(&mut *tx)
                .await?;
        if renewed.rows_affected() == 0 {
            return Err(self.fence.refused());
        }
        let mut gone = Vec::new();
        for row in leases(&mut tx)
            .await?
            .into_iter()
            .filter(|r| r.name != self.fence.name && r.dead(now, &here))
        {
            // Compared with what was read: a lease renewed meanwhile stays.
            let taken = sqlx::query("DELETE FROM replicas WHERE name = $1 AND lease_until_us = $2")
                .bind(&row.name)
                .bind(row.lease_until_us)
                .execute(&mut *tx)
                .await?;
            if taken.rows_affected() > 0 {
                gone.push(row);
            }
        }
        let orphans = if gone.is_empty() {
            Vec::new()
        } else {
            end_orphans(&mut tx, now, self.fence.epoch, |id| {
                gone.iter().any(|r| owned_by(id, &r.name))
            })
            .await?
        };
        sqlx::query("DELETE FROM write_batches WHERE written_us < $1")
            .bind(now - KEEP_BATCH_IDS_US)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        if !gone.is_empty() {
            tracing::warn!(
                orchestrators = ?gone.iter().map(|r| r.describe(now)).collect::<Vec<_>>(),
                trials = orphans.len(),
                "orchestrators stopped renewing their lease; their open trials are marked interrupted"
            );
        }
        Ok(orphans)
    }

    /// Renews the lease every third of its length, sweeping the others'
    /// ([`Lease::keep`]), until it is lost or `stop` is cancelled.
    pub async fn keep_alive(self, stop: CancellationToken) {
        let every = self.duration / 3;
        loop {
            tokio::select! {
                () = tokio::time::sleep(every) => {}
                () = stop.cancelled() => return,
                () = self.fence.lost.cancelled() => return,
            }
            match self.keep().await {
                Ok(_) => {}
                Err(e @ DatastoreError::Fenced(_)) => {
                    tracing::error!(error = %e, "this orchestrator's lease was lost");
                    return;
                }
                Err(e) => tracing::error!(error = %e, "cannot renew this orchestrator's lease"),
            }
        }
    }

    /// Gives the lease up (at shutdown, after this orchestrator's trials
    /// ended): the others stop forwarding here at once, and another sole
    /// orchestrator may start.
    ///
    /// # Errors
    /// The database's.
    pub async fn release(&self) -> Result<(), DatastoreError> {
        sqlx::query("DELETE FROM replicas WHERE name = $1 AND epoch = $2")
            .bind(&self.fence.name)
            .bind(self.fence.epoch)
            .execute(self.store.pool())
            .await?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_holder_here_runs_while_its_process_does() {
        let here = Holder::this_process();
        assert_eq!(here.runs_here(&here), Some(true));
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        child.wait().unwrap();
        let gone = Holder {
            host: here.host.clone(),
            pid,
        };
        assert_eq!(gone.runs_here(&here), Some(false), "a reaped child");
        let elsewhere = Holder {
            host: format!("{}-elsewhere", here.host),
            pid,
        };
        assert_eq!(elsewhere.runs_here(&here), None, "another machine's");
        let unknown = Holder {
            host: here.host.clone(),
            pid: 0,
        };
        assert_eq!(unknown.runs_here(&here), None, "a row that does not say");
    }

    #[test]
    fn a_holder_elsewhere_is_waited_for_until_it_renews() {
        let here = Holder::this_process();
        let elsewhere = |lease_until_us| LeaseRow {
            name: "r1".to_owned(),
            address: "https://r1:50051".to_owned(),
            lease_until_us,
            holder: Holder {
                host: "another-machine".to_owned(),
                pid: 7,
            },
        };
        let mut seen = HashMap::new();
        let row = elsewhere(1_500_000);
        let wait = wait_or_refuse(&[&row], &mut seen, &here, 1_000_000).unwrap();
        assert_eq!(
            wait,
            Duration::from_millis(600),
            "to its lease's end, and a little"
        );
        // Not renewed since: still waited for.
        assert!(wait_or_refuse(&[&row], &mut seen, &here, 1_400_000).is_ok());
        // Renewed: alive, refused, and named.
        let renewed = elsewhere(4_000_000);
        let refused = wait_or_refuse(&[&renewed], &mut seen, &here, 1_600_000).unwrap_err();
        let said = refused.to_string();
        assert!(
            said.contains("replica \"r1\" at https://r1:50051")
                && said.contains("pid 7 on another-machine"),
            "{said}"
        );
        // A holder here that runs is refused at once.
        let mine = LeaseRow {
            holder: here.clone(),
            ..elsewhere(1_500_000)
        };
        assert!(wait_or_refuse(&[&mine], &mut HashMap::new(), &here, 1_000_000).is_err());
    }

    #[test]
    fn trials_belong_to_the_lease_their_id_names() {
        assert!(owned_by("r1.0192", "r1"));
        assert!(!owned_by("r1.0192", "r2"));
        assert!(owned_by("0192-aa", SOLE));
        assert!(!owned_by("0192-aa", "r1"));
        assert!(!owned_by("r1.0192", SOLE));
    }
}
