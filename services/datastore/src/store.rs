//! The sqlx implementation.

use std::sync::Arc;

use sqlx::any::{AnyPoolOptions, AnyRow};
use sqlx::{AnyPool, Row};
use tandem_serving::redact::redacted;

use super::error::DatastoreError;
use super::fence::Fence;
use super::interrupt::interrupt_on;
use super::records::{StepCount, StepRow, TrialEnd, TrialFilter, TrialRow};
use super::retry::{READ_OUTAGE, retry};
use super::rows::{enum_text, step_from, trial_from};
use super::write::{Writer, Written};

/// Which database a datastore runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// An SQLite file (WAL).
    Sqlite,
    /// A PostgreSQL server.
    Postgres,
}

/// A connection pool with the schema migrated.
#[derive(Debug, Clone)]
pub struct Datastore {
    pool: AnyPool,
    writer: Writer,
    /// The lease this handle's recording writes are fenced by (see
    /// `lease.rs`); none for readers, tools and tests.
    fence: Option<Arc<Fence>>,
}

static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("./migrations");

impl Datastore {
    /// Connects to `url` and migrates the schema.
    ///
    /// # Errors
    /// [`DatastoreError::UnsupportedUrl`], or the database's error.
    pub async fn connect(url: &str) -> Result<Self, DatastoreError> {
        sqlx::any::install_default_drivers();
        let (backend, url) = if let Some(rest) = url.strip_prefix("sqlite://") {
            let sep = if rest.contains('?') { '&' } else { '?' };
            let url = if rest.contains("mode=") {
                url.to_owned()
            } else {
                format!("{url}{sep}mode=rwc")
            };
            (Backend::Sqlite, url)
        } else if url.starts_with("postgres://") || url.starts_with("postgresql://") {
            (Backend::Postgres, url.to_owned())
        } else {
            return Err(DatastoreError::UnsupportedUrl(redacted(url)));
        };
        let connections = if backend == Backend::Sqlite { 4 } else { 16 };
        let sqlite = backend == Backend::Sqlite;
        let pool = AnyPoolOptions::new()
            .max_connections(connections)
            .after_connect(move |conn, _| {
                Box::pin(async move {
                    if sqlite {
                        // Per connection in SQLite: refuse steps of unknown trials.
                        sqlx::query("PRAGMA foreign_keys = ON")
                            .execute(&mut *conn)
                            .await?;
                        // In WAL mode NORMAL keeps every committed transaction
                        // through a crash of the process (what "nothing is
                        // lost when a process stops" asks); only a power cut
                        // can take the last ones. FULL fsyncs every commit,
                        // which was a twentieth of the server's time at load.
                        sqlx::query("PRAGMA synchronous = NORMAL")
                            .execute(conn)
                            .await?;
                    }
                    Ok(())
                })
            })
            .connect(&url)
            .await?;
        if backend == Backend::Sqlite {
            // WAL persists in the file: readers do not block the writer.
            sqlx::query("PRAGMA journal_mode=WAL")
                .execute(&pool)
                .await?;
        }
        MIGRATOR.run(&pool).await?;
        let writer = match backend {
            Backend::Sqlite => Writer::Sqlite(pool.clone()),
            // One connection per writer task; a second for the trial rows
            // a `StartTrial` writes beside a batch in flight.
            Backend::Postgres => Writer::Postgres(
                sqlx::postgres::PgPoolOptions::new()
                    .max_connections(2)
                    .connect(&url)
                    .await?,
            ),
        };
        Ok(Self {
            pool,
            writer,
            fence: None,
        })
    }

    /// The same datastore, its recording writes fenced by `fence`.
    pub(super) fn fenced(&self, fence: Arc<Fence>) -> Self {
        Self {
            fence: Some(fence),
            ..self.clone()
        }
    }

    /// The backend.
    pub fn backend(&self) -> Backend {
        match self.writer {
            Writer::Sqlite(_) => Backend::Sqlite,
            Writer::Postgres(_) => Backend::Postgres,
        }
    }

    /// Records a new trial.
    ///
    /// # Errors
    /// [`DatastoreError::Conflict`] if the id exists.
    pub async fn insert_trial(&self, t: &TrialRow) -> Result<(), DatastoreError> {
        self.write(std::slice::from_ref(t), &[], &[]).await
    }

    /// Appends steps in one transaction: all of them are stored, or none.
    ///
    /// # Errors
    /// [`DatastoreError::Conflict`] for a step already recorded or an
    /// unknown trial.
    pub async fn append_steps(&self, steps: &[StepRow]) -> Result<(), DatastoreError> {
        self.write(&[], steps, &[]).await
    }

    /// New trials, their steps, then trial ends, in one transaction, under
    /// a fresh batch id (see [`Datastore::write_batch`]).
    ///
    /// # Errors
    /// As [`Datastore::write_batch`].
    pub async fn write(
        &self,
        trials: &[TrialRow],
        steps: &[StepRow],
        ends: &[TrialEnd],
    ) -> Result<(), DatastoreError> {
        let id = uuid::Uuid::now_v7().to_string();
        self.write_batch(&id, trials, steps, ends).await.map(drop)
    }

    /// New trials, their steps, then trial ends, in one transaction (what
    /// the trial writer commits for everything queued at once), recorded
    /// under `batch_id`: written again with the same id (a retry whose
    /// first commit went through, its answer lost), it is found done and
    /// written no second time ([`Written::Before`]). Steps go in as bulk
    /// inserts (see the `write` module), not a statement per row, which is
    /// what lets one writer keep up with hundreds of trials. A fenced
    /// handle first checks its lease.
    ///
    /// # Errors
    /// [`DatastoreError::Conflict`] as [`Datastore::insert_trial`] and
    /// [`Datastore::append_steps`]; [`DatastoreError::UnknownTrial`] for an
    /// end of a trial not recorded; [`DatastoreError::Fenced`] when the
    /// lease was taken over. Nothing is written then.
    pub async fn write_batch(
        &self,
        batch_id: &str,
        trials: &[TrialRow],
        steps: &[StepRow],
        ends: &[TrialEnd],
    ) -> Result<Written, DatastoreError> {
        self.writer
            .write(batch_id, self.fence.as_deref(), trials, steps, ends)
            .await
    }

    /// Marks a trial ended.
    ///
    /// # Errors
    /// [`DatastoreError::UnknownTrial`].
    pub async fn end_trial(
        &self,
        id: &str,
        ended_us: i64,
        outcome: tandem_proto::v1::TrialOutcome,
        metrics: &tandem_env::EpisodeMetrics,
    ) -> Result<(), DatastoreError> {
        let end = TrialEnd {
            id: id.to_owned(),
            ended_us,
            outcome,
            metrics: *metrics,
            error: String::new(),
        };
        self.write(&[], &[], std::slice::from_ref(&end)).await
    }

    /// The ids of the trials not ended.
    ///
    /// # Errors
    /// The database's error.
    pub async fn open_trials(&self) -> Result<Vec<String>, DatastoreError> {
        retry(READ_OUTAGE, || async {
            Ok(
                sqlx::query_scalar("SELECT id FROM trials WHERE ended_us IS NULL")
                    .fetch_all(&self.pool)
                    .await?,
            )
        })
        .await
    }

    /// Ends trials `ids` — their orchestrator stopped without ending them —
    /// as `interrupted` at `ended_us` (or at a trial's last step, when that
    /// is later), with the metrics of the steps they kept; one already
    /// ended keeps its end.
    ///
    /// # Errors
    /// The database's error.
    pub async fn interrupt(&self, ids: &[String], ended_us: i64) -> Result<(), DatastoreError> {
        let mut tx = self.pool.begin().await?;
        let epoch = self.fence.as_ref().map_or(0, |f| f.epoch);
        interrupt_on(&mut tx, ids, ended_us, epoch).await?;
        tx.commit().await?;
        Ok(())
    }

    /// The pool, for the other parts of the datastore.
    pub(crate) fn pool(&self) -> &AnyPool {
        &self.pool
    }

    /// One trial.
    ///
    /// # Errors
    /// [`DatastoreError::UnknownTrial`].
    pub async fn trial(&self, id: &str) -> Result<TrialRow, DatastoreError> {
        let row = retry(READ_OUTAGE, || async {
            Ok(sqlx::query("SELECT * FROM trials WHERE id = $1")
                .bind(id)
                .fetch_optional(&self.pool)
                .await?)
        })
        .await?
        .ok_or_else(|| DatastoreError::UnknownTrial(id.to_owned()))?;
        trial_from(&row)
    }

    /// Trials matching `filter`, newest first.
    ///
    /// # Errors
    /// The database's error.
    pub async fn list_trials(&self, filter: &TrialFilter) -> Result<Vec<TrialRow>, DatastoreError> {
        // Unset filters compare against NULL and pass; one statement serves all.
        let rows = retry(READ_OUTAGE, || async {
            Ok(sqlx::query(
            "SELECT * FROM trials WHERE ($1 IS NULL OR started_us >= $1) AND ($2 IS NULL OR started_us < $2) \
             AND ($3 IS NULL OR kind = $3) AND ($4 IS NULL OR human = $4) AND ($5 IS NULL OR agent_version = $5) \
             ORDER BY started_us DESC, id LIMIT $6",
        )
        .bind(filter.started_after_us)
        .bind(filter.started_before_us)
        .bind(filter.kind.map(enum_text))
        .bind(&filter.human)
        .bind(&filter.agent_version)
        .bind(filter.limit.map_or(i64::MAX, i64::from))
        .fetch_all(&self.pool)
        .await?)
        })
        .await?;
        rows.iter().map(trial_from).collect()
    }

    /// The steps of a trial from `from_step` on, in order.
    ///
    /// # Errors
    /// The database's error, or [`DatastoreError::Corrupt`].
    pub async fn steps(
        &self,
        trial_id: &str,
        from_step: u32,
    ) -> Result<Vec<StepRow>, DatastoreError> {
        let rows = retry(READ_OUTAGE, || async {
            Ok(
                sqlx::query("SELECT * FROM steps WHERE trial_id = $1 AND step >= $2 ORDER BY step")
                    .bind(trial_id)
                    .bind(i64::from(from_step))
                    .fetch_all(&self.pool)
                    .await?,
            )
        })
        .await?;
        rows.iter().map(step_from).collect()
    }

    /// Deletes trials and their steps; returns how many trials went.
    ///
    /// # Errors
    /// The database's error.
    pub async fn delete_trials(&self, ids: &[String]) -> Result<u64, DatastoreError> {
        let mut tx = self.pool.begin().await?;
        let mut deleted = 0;
        for id in ids {
            sqlx::query("DELETE FROM steps WHERE trial_id = $1")
                .bind(id)
                .execute(&mut *tx)
                .await?;
            deleted += sqlx::query("DELETE FROM trials WHERE id = $1")
                .bind(id)
                .execute(&mut *tx)
                .await?
                .rows_affected();
        }
        tx.commit().await?;
        Ok(deleted)
    }

    /// Closes the pool, waiting for in-flight work (a clean shutdown).
    pub async fn close(&self) {
        self.writer.close().await;
        self.pool.close().await;
    }

    /// Every trial's [`StepCount`], for an integrity check.
    ///
    /// # Errors
    /// The database's error.
    pub async fn step_counts(&self) -> Result<Vec<StepCount>, DatastoreError> {
        let rows = retry(READ_OUTAGE, || async {
            Ok(sqlx::query(
            "SELECT trial_id, COUNT(*) AS n, COUNT(DISTINCT step) AS d,              CAST(MAX(step) AS BIGINT) AS m FROM steps GROUP BY trial_id",
        )
        .fetch_all(&self.pool)
        .await?)
        })
        .await?;
        let count = |row: &AnyRow, column: &str| -> Result<u64, DatastoreError> {
            let n: i64 = row.try_get(column)?;
            u64::try_from(n).map_err(|_| DatastoreError::Corrupt(format!("{column} {n}")))
        };
        rows.iter()
            .map(|row| {
                let last = count(row, "m")?;
                Ok(StepCount {
                    trial_id: row.try_get("trial_id")?,
                    rows: count(row, "n")?,
                    distinct: count(row, "d")?,
                    last: u32::try_from(last)
                        .map_err(|_| DatastoreError::Corrupt(format!("step {last}")))?,
                })
            })
            .collect()
    }
}
