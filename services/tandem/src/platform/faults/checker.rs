//! The checker: once every orchestrator is stopped, it reads the datastore
//! with its own SQL (apart from the orchestrator's code) and holds every
//! client's log against it, counting the anomalies the ownership rule
//! forbids:
//! - **durable steps missing**: a trial has fewer stored steps than a
//!   client was told were committed, or a gap below its highest stored step;
//! - **steps after the end**: a step stamped later than its trial's end;
//! - **two ends, or none**: an end written twice (`ends` > 1), a trial left
//!   open, or a trial a client was told started that is not stored;
//! - **two owners**: a step written under another lease epoch than the one
//!   that created its trial, or an end by another epoch that is not a
//!   takeover's interrupt;
//! - **ALREADY_EXISTS** answered to a client for its own start.

use std::collections::{BTreeMap, HashMap};

use anyhow::Result;
use serde::Serialize;
use sqlx::Row;

use super::clients::Log;

/// What the datastore holds of one trial.
#[derive(Debug, Clone)]
pub struct Stored {
    id: String,
    epoch: i64,
    end_epoch: Option<i64>,
    ends: i64,
    outcome: Option<String>,
    rows: i64,
    distinct: i64,
    last: Option<i64>,
    foreign: i64,
    late: i64,
}

/// Every trial in the datastore at `url`, with its steps' summary.
///
/// # Errors
/// The database's.
pub async fn read(url: &str) -> Result<Vec<Stored>> {
    sqlx::any::install_default_drivers();
    let pool = sqlx::AnyPool::connect(url).await?;
    let rows = sqlx::query(
        "SELECT t.id, t.epoch, t.end_epoch, CAST(t.ends AS BIGINT) AS ends, t.outcome, \
         COUNT(s.step) AS n, COUNT(DISTINCT s.step) AS d, CAST(MAX(s.step) AS BIGINT) AS last, \
         COALESCE(SUM(CASE WHEN s.epoch <> t.epoch THEN 1 ELSE 0 END), 0) AS foreign_steps, \
         COALESCE(SUM(CASE WHEN s.time_us > t.ended_us THEN 1 ELSE 0 END), 0) AS late \
         FROM trials t LEFT JOIN steps s ON s.trial_id = t.id \
         GROUP BY t.id, t.epoch, t.end_epoch, t.ends, t.outcome",
    )
    .fetch_all(&pool)
    .await?;
    pool.close().await;
    rows.iter()
        .map(|r| {
            Ok(Stored {
                id: r.try_get("id")?,
                epoch: r.try_get("epoch")?,
                end_epoch: r.try_get("end_epoch")?,
                ends: r.try_get("ends")?,
                outcome: r.try_get("outcome")?,
                rows: r.try_get("n")?,
                distinct: r.try_get("d")?,
                last: r.try_get("last")?,
                foreign: r.try_get("foreign_steps")?,
                late: r.try_get("late")?,
            })
        })
        .collect()
}

/// The anomalies found, by kind, with up to [`EXAMPLES`] trial ids each.
#[derive(Debug, Default, Clone, Serialize)]
pub struct Anomalies {
    /// Steps a client was told were durable that are not stored.
    pub durable_steps_missing: u64,
    /// Steps missing below a trial's highest stored step.
    pub gap_steps: u64,
    /// Steps stamped after their trial's end.
    pub steps_after_end: u64,
    /// Trials whose end was written more than once.
    pub two_ends: u64,
    /// Trials left open, or started (a client was told) but not stored.
    pub no_end: u64,
    /// Trials written under two lease epochs (beyond a takeover's
    /// interrupt).
    pub two_owners: u64,
    /// Starts answered ALREADY_EXISTS.
    pub already_exists: u64,
    /// Some trials of each kind, to look at.
    pub examples: BTreeMap<String, Vec<String>>,
}

/// How many trial ids each kind keeps as examples.
pub const EXAMPLES: usize = 5;

impl Anomalies {
    /// All of them.
    pub fn total(&self) -> u64 {
        self.durable_steps_missing
            + self.gap_steps
            + self.steps_after_end
            + self.two_ends
            + self.no_end
            + self.two_owners
            + self.already_exists
    }

    fn found(&mut self, kind: &str, id: &str) {
        let ids = self.examples.entry(kind.to_owned()).or_default();
        if ids.len() < EXAMPLES {
            ids.push(id.to_owned());
        }
    }
}

/// Holds the clients' `log` against what is `stored`.
pub fn check(stored: &[Stored], log: &Log) -> Anomalies {
    let mut a = Anomalies {
        already_exists: log.already_exists.len() as u64,
        ..Anomalies::default()
    };
    let by_id: HashMap<&str, &Stored> = stored.iter().map(|s| (s.id.as_str(), s)).collect();
    for t in stored {
        let span = t.last.map_or(0, |l| l + 1);
        if t.distinct < span {
            a.gap_steps += (span - t.distinct) as u64;
            a.found("gap_steps", &t.id);
        }
        if t.late > 0 {
            a.steps_after_end += t.late as u64;
            a.found("steps_after_end", &t.id);
        }
        if t.ends > 1 {
            a.two_ends += 1;
            a.found("two_ends", &t.id);
        }
        if t.outcome.is_none() {
            a.no_end += 1;
            a.found("no_end", &t.id);
        }
        let foreign_end = t.end_epoch.is_some_and(|e| e != t.epoch)
            && t.outcome.as_deref() != Some("interrupted");
        if t.foreign > 0 || foreign_end {
            a.two_owners += 1;
            a.found("two_owners", &t.id);
        }
        debug_assert!(t.rows >= t.distinct);
    }
    for (id, seen) in &log.trials {
        match by_id.get(id.as_str()) {
            None => {
                a.no_end += 1;
                a.found("no_end", id);
            }
            Some(t) => {
                let missing = i64::from(seen.durable) - t.distinct;
                if missing > 0 {
                    a.durable_steps_missing += missing as u64;
                    a.found("durable_steps_missing", id);
                }
            }
        }
    }
    a
}

/// The stored trials by outcome, and their steps.
pub fn outcomes(stored: &[Stored]) -> (BTreeMap<String, u64>, u64) {
    let mut by = BTreeMap::new();
    for t in stored {
        *by.entry(t.outcome.clone().unwrap_or_else(|| "open".into()))
            .or_default() += 1;
    }
    (by, stored.iter().map(|t| t.rows as u64).sum())
}

#[cfg(test)]
mod tests {
    use super::super::clients::TrialLog;
    use super::*;
    use tandem_datastore::Datastore;

    /// A trial row and its steps (`(step, epoch, time_us)`), written with
    /// plain SQL as any writer could.
    async fn put(
        pool: &sqlx::AnyPool,
        id: &str,
        (epoch, end): (i64, Option<(i64, i64, &str, i64)>),
        steps: &[(i64, i64, i64)],
    ) {
        sqlx::query(
            "INSERT INTO trials (id, kind, human, agent_version, spec_json, layout_json, \
             started_us, ended_us, outcome, epoch, end_epoch, ends) \
             VALUES ($1, 'shared', 'medium', 'v', '{}', '{}', 0, $2, $3, $4, $5, $6)",
        )
        .bind(id)
        .bind(end.map(|e| e.0))
        .bind(end.map(|e| e.2))
        .bind(epoch)
        .bind(end.map(|e| e.1))
        .bind(end.map_or(0, |e| e.3))
        .execute(pool)
        .await
        .unwrap();
        for (step, epoch, time) in steps {
            sqlx::query(
                "INSERT INTO steps (trial_id, step, state_json, trees_json, human_action, \
                 executed_action, overridden, z1_json, r1, r2, reward, event, terminated, \
                 truncated, time_us, degraded, epoch) \
                 VALUES ($1, $2, '{}', '[]', 1, 1, 0, '[]', 0, 0, 0, 'none', 0, 0, $3, 0, $4)",
            )
            .bind(id)
            .bind(step)
            .bind(time)
            .bind(epoch)
            .execute(pool)
            .await
            .unwrap();
        }
    }

    #[tokio::test]
    async fn each_kind_of_anomaly_is_found_in_a_real_datastore_and_a_clean_trial_is_not() {
        let dir = tempfile::tempdir().unwrap();
        let url = format!("sqlite://{}", dir.path().join("t.db").display());
        Datastore::connect(&url).await.unwrap().close().await;
        let pool = sqlx::AnyPool::connect(&url).await.unwrap();
        let done = |at| Some((at, 3, "terminated", 1));
        // Clean: three steps by its creator, ended by it once.
        put(
            &pool,
            "clean",
            (3, done(100)),
            &[(0, 3, 10), (1, 3, 20), (2, 3, 30)],
        )
        .await;
        // A takeover's interrupt under another epoch is no anomaly.
        let taken = Some((50, 4, "interrupted", 1));
        put(&pool, "taken", (3, taken), &[(0, 3, 10)]).await;
        put(&pool, "gap", (3, done(100)), &[(0, 3, 10), (2, 3, 30)]).await;
        put(&pool, "late", (3, done(100)), &[(0, 3, 10), (1, 3, 150)]).await;
        put(&pool, "twice", (3, Some((100, 3, "terminated", 2))), &[]).await;
        put(&pool, "open", (3, None), &[(0, 3, 10)]).await;
        put(&pool, "foreign", (3, done(100)), &[(0, 3, 10), (1, 5, 20)]).await;
        let stolen = Some((100, 5, "terminated", 1));
        put(&pool, "stolen", (3, stolen), &[]).await;
        pool.close().await;

        let stored = read(&url).await.unwrap();
        let told = |id: &str, durable| {
            (
                id.to_owned(),
                TrialLog {
                    id: id.to_owned(),
                    durable,
                    ..TrialLog::default()
                },
            )
        };
        let log = Log {
            // "clean" kept all three it acknowledged; "taken" lost one of
            // two; "ghost" was started but never stored.
            trials: [told("clean", 3), told("taken", 2), told("ghost", 0)].into(),
            already_exists: vec!["the record conflicts".into()],
            ..Log::default()
        };
        let a = check(&stored, &log);
        assert_eq!(a.durable_steps_missing, 1, "{a:?}");
        assert_eq!(a.gap_steps, 1, "{a:?}");
        assert_eq!(a.steps_after_end, 1, "{a:?}");
        assert_eq!(a.two_ends, 1, "{a:?}");
        assert_eq!(a.no_end, 2, "open, and ghost: {a:?}");
        assert_eq!(a.two_owners, 2, "foreign, stolen: {a:?}");
        assert_eq!(a.already_exists, 1);
        assert_eq!(a.total(), 9);
        let flagged: Vec<&String> = a.examples.values().flatten().collect();
        assert!(!flagged.iter().any(|id| *id == "clean"), "{flagged:?}");
        assert_eq!(a.examples["durable_steps_missing"], ["taken"]);
        let (by, steps) = outcomes(&stored);
        assert_eq!((by["terminated"], by["interrupted"], by["open"]), (6, 1, 1));
        assert_eq!(steps, 11);
    }
}
