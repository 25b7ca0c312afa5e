//! The recording writes: new trials, their steps and their ends, one
//! transaction per batch.
//!
//! The two backends write steps the way each is fastest at. SQLite takes
//! multi-row `INSERT … VALUES` statements through sqlx's `Any` pool.
//! PostgreSQL gets a pool of its own, because `Any` has no `COPY`: a whole
//! batch of steps is one `COPY steps FROM STDIN`, the server's bulk-load
//! path. On this project's 2-core machine PostgreSQL 15 loaded 200,000 step
//! rows by `COPY` in 1.4–1.6 s against 1.8–1.9 s as one `INSERT … SELECT *
//! FROM UNNEST(…)` of an array a column (what this was before), the foreign
//! key to `trials` checked in both (docs/benchmarks.md).

use std::borrow::Cow;

use sqlx::AnyPool;
use sqlx::postgres::PgPool;

use super::error::DatastoreError;
use super::fence::Fence;
use super::records::{StepRow, TrialEnd, TrialRow};
use super::rows::{enum_text, json};
use super::wire::now_us;

/// Where recording writes go.
#[derive(Debug, Clone)]
pub(super) enum Writer {
    /// The datastore's own `Any` pool (SQLite).
    Sqlite(AnyPool),
    /// A PostgreSQL pool beside the `Any` one, for array binds.
    Postgres(PgPool),
}

/// Step rows per multi-row `INSERT` on SQLite (20 parameters each, well
/// under SQLite's 32,766 bound parameters).
const ROWS_PER_INSERT: usize = 64;

/// The columns of a step row, in the order both inserts bind them.
const STEP_COLUMNS: &str = "trial_id, step, state_json, trees_json, human_action, agent_action, \
     executed_action, overridden, z1_json, r1, r2, reward, event, terminated, truncated, time_us, \
     after_json, options_json, degraded, epoch";
const STEP_PARAMS: usize = 20;

const INSERT_TRIAL: &str = "INSERT INTO trials (id, kind, human, agent_version, spec_json, \
     layout_json, started_us, ended_us, outcome, metrics_json, epoch, end_epoch, ends) \
     VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13)";

/// Counts the ends written (`ends`), so a trial ended twice shows.
const END_TRIAL: &str = "UPDATE trials SET ended_us = $1, outcome = $2, metrics_json = $3, \
     error = $4, end_epoch = $5, ends = ends + 1 WHERE id = $6";

/// Whether a batch was written by this call or found written before.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Written {
    /// Committed now.
    Now,
    /// Its id was already stored: an earlier attempt committed it (its
    /// answer was lost), so nothing was written again.
    Before,
}

/// Records a batch's id in its own transaction; 0 rows when it is there.
const INSERT_BATCH: &str =
    "INSERT INTO write_batches (id, written_us) VALUES ($1, $2) ON CONFLICT (id) DO NOTHING";

/// One batch in one transaction on `$pool`: its id (a batch found written
/// is done), the fence (`$fenced(&mut tx, fence)` says whether the lease
/// still has its epoch; every row is stamped with that epoch, 0 unfenced),
/// the trial rows, then the steps by `$insert_steps(&mut tx, steps,
/// epoch)`, then the ends. The same statements and binds on either
/// backend; only the pool's type differs.
macro_rules! write_batch {
    ($pool:expr, $id:expr, $fence:expr, $trials:expr, $steps:expr, $ends:expr, $fenced:expr, $insert_steps:expr) => {{
        let mut tx = $pool.begin().await?;
        let fresh = sqlx::query(INSERT_BATCH)
            .bind($id)
            .bind(now_us())
            .execute(&mut *tx)
            .await?;
        if fresh.rows_affected() == 0 {
            return Ok(Written::Before);
        }
        let epoch = $fence.map_or(0, |f: &Fence| f.epoch);
        if let Some(fence) = $fence
            && !$fenced(&mut tx, fence).await?
        {
            return Err(fence.refused());
        }
        for t in $trials {
            sqlx::query(INSERT_TRIAL)
                .bind(&t.id)
                .bind(enum_text(t.kind))
                .bind(&t.human)
                .bind(&t.agent_version)
                .bind(&t.spec_json)
                .bind(json(&t.layout))
                .bind(t.started_us)
                .bind(t.ended_us)
                .bind(t.outcome.map(enum_text))
                .bind(t.metrics.as_ref().map(json))
                .bind(epoch)
                .bind(t.outcome.as_ref().map(|_| epoch))
                .bind(i32::from(t.outcome.is_some()))
                .execute(&mut *tx)
                .await
                .map_err(conflict_or)?;
        }
        $insert_steps(&mut tx, $steps, epoch).await?;
        for end in $ends {
            let done = sqlx::query(END_TRIAL)
                .bind(end.ended_us)
                .bind(enum_text(end.outcome))
                .bind(json(&end.metrics))
                .bind(Some(&end.error).filter(|e| !e.is_empty()))
                .bind(epoch)
                .bind(&end.id)
                .execute(&mut *tx)
                .await?;
            if done.rows_affected() == 0 {
                return Err(DatastoreError::UnknownTrial(end.id.clone()));
            }
        }
        tx.commit().await?;
        Ok(Written::Now)
    }};
}

impl Writer {
    /// Writes one batch, `id`, fenced by `fence`: all of it, or nothing.
    pub(super) async fn write(
        &self,
        id: &str,
        fence: Option<&Fence>,
        trials: &[TrialRow],
        steps: &[StepRow],
        ends: &[TrialEnd],
    ) -> Result<Written, DatastoreError> {
        match self {
            Writer::Sqlite(pool) => {
                write_batch!(
                    pool,
                    id,
                    fence,
                    trials,
                    steps,
                    ends,
                    sqlite_fence,
                    sqlite_steps
                )
            }
            Writer::Postgres(pool) => {
                write_batch!(
                    pool,
                    id,
                    fence,
                    trials,
                    steps,
                    ends,
                    postgres_fence,
                    postgres_steps
                )
            }
        }
    }

    /// Closes the writer's own pool (the SQLite one is the datastore's).
    pub(super) async fn close(&self) {
        if let Writer::Postgres(pool) = self {
            pool.close().await;
        }
    }
}

pub(crate) fn conflict_or(e: sqlx::Error) -> DatastoreError {
    match &e {
        sqlx::Error::Database(db) if db.is_unique_violation() || db.is_foreign_key_violation() => {
            DatastoreError::Conflict(db.message().to_owned())
        }
        _ => DatastoreError::Database(e),
    }
}

/// SQLite: whether `fence`'s lease row still has its epoch. An update, so
/// the transaction holds the write lock from here: no takeover can commit
/// between the check and the batch.
async fn sqlite_fence(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    fence: &Fence,
) -> Result<bool, DatastoreError> {
    let held = sqlx::query("UPDATE replicas SET epoch = epoch WHERE name = $1 AND epoch = $2")
        .bind(&fence.name)
        .bind(fence.epoch)
        .execute(&mut **tx)
        .await?;
    Ok(held.rows_affected() > 0)
}

/// PostgreSQL: the same, with the row locked `FOR SHARE` until the commit,
/// so a takeover (which deletes the row) waits for this batch, and the
/// holder's concurrent batches do not wait for each other.
async fn postgres_fence(
    tx: &mut sqlx::Transaction<'_, sqlx::Postgres>,
    fence: &Fence,
) -> Result<bool, DatastoreError> {
    let held = sqlx::query("SELECT 1 FROM replicas WHERE name = $1 AND epoch = $2 FOR SHARE")
        .bind(&fence.name)
        .bind(fence.epoch)
        .fetch_optional(&mut **tx)
        .await?;
    Ok(held.is_some())
}

/// SQLite: multi-row inserts of [`ROWS_PER_INSERT`] rows, then single rows
/// for the remainder, so the connection keeps two statement shapes prepared.
async fn sqlite_steps(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    steps: &[StepRow],
    epoch: i64,
) -> Result<(), DatastoreError> {
    let mut chunks = steps.chunks_exact(ROWS_PER_INSERT);
    for rows in &mut chunks {
        sqlite_insert(tx, rows, epoch).await?;
    }
    for row in chunks.remainder() {
        sqlite_insert(tx, std::slice::from_ref(row), epoch).await?;
    }
    Ok(())
}

/// One multi-row `INSERT` of `rows`, with positional `?` placeholders: with
/// numbered ones, binding looks every name up in a list as long as the
/// statement (quadratic in its rows).
async fn sqlite_insert(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    rows: &[StepRow],
    epoch: i64,
) -> Result<(), DatastoreError> {
    let row = format!("({})", vec!["?"; STEP_PARAMS].join(", "));
    let sql = format!(
        "INSERT INTO steps ({STEP_COLUMNS}) VALUES {}",
        vec![row; rows.len()].join(", ")
    );
    // Only placeholders are generated; every value is bound.
    let mut query = sqlx::query(sqlx::AssertSqlSafe(sql));
    for s in rows {
        query = query
            .bind(&s.trial_id)
            .bind(i64::from(s.step))
            .bind(json(&s.state))
            .bind(json(&s.trees))
            .bind(i32::from(s.human_action))
            .bind(s.agent_action.map(i32::from))
            .bind(i32::from(s.executed_action))
            .bind(i32::from(s.overridden))
            .bind(json(&s.z1))
            .bind(s.r1)
            .bind(s.r2)
            .bind(s.reward)
            .bind(enum_text(s.event))
            .bind(i32::from(s.terminated))
            .bind(i32::from(s.truncated))
            .bind(s.time_us)
            .bind(s.after.as_ref().map(json))
            .bind(s.options.as_ref().map(json))
            .bind(i32::from(s.degraded))
            .bind(epoch);
    }
    query.execute(&mut **tx).await.map_err(conflict_or)?;
    Ok(())
}

/// PostgreSQL: every step of the batch in one `COPY steps FROM STDIN`, the
/// server's bulk-load path, in its text format ([`copy_row`]).
async fn postgres_steps(
    tx: &mut sqlx::Transaction<'_, sqlx::Postgres>,
    steps: &[StepRow],
    epoch: i64,
) -> Result<(), DatastoreError> {
    if steps.is_empty() {
        return Ok(());
    }
    let mut data = String::with_capacity(steps.len() * COPY_ROW_BYTES);
    for s in steps {
        copy_row(&mut data, s, epoch);
    }
    let mut copy = tx
        .copy_in_raw(&format!("COPY steps ({STEP_COLUMNS}) FROM STDIN"))
        .await?;
    // A copy dropped unfinished (an error on the way) is cancelled: sqlx
    // sends the server CopyFail, and the transaction rolls back.
    copy.send(data.as_bytes()).await?;
    copy.finish().await.map_err(conflict_or)?;
    Ok(())
}

/// About what one step takes in `COPY` text (most are 300–500 bytes).
const COPY_ROW_BYTES: usize = 512;

/// Appends `s` as one line of `COPY`'s text format: the columns of
/// [`STEP_COLUMNS`] in order, tab-separated, `\N` for NULL, text escaped.
/// Numbers are written as Rust prints them, which PostgreSQL reads back
/// exactly (a float's shortest round-trip form, `inf` and `NaN` included).
fn copy_row(out: &mut String, s: &StepRow, epoch: i64) {
    let number = |n: &dyn std::fmt::Display| Some(Cow::Owned(n.to_string()));
    let columns: [Option<Cow<'_, str>>; STEP_PARAMS] = [
        Some(Cow::Borrowed(&s.trial_id)),
        number(&s.step),
        Some(Cow::Owned(json(&s.state))),
        Some(Cow::Owned(json(&s.trees))),
        number(&s.human_action),
        s.agent_action.and_then(|a| number(&a)),
        number(&s.executed_action),
        number(&i32::from(s.overridden)),
        Some(Cow::Owned(json(&s.z1))),
        number(&s.r1),
        number(&s.r2),
        number(&s.reward),
        Some(Cow::Owned(enum_text(s.event))),
        number(&i32::from(s.terminated)),
        number(&i32::from(s.truncated)),
        number(&s.time_us),
        s.after.as_ref().map(|a| Cow::Owned(json(a))),
        s.options.as_ref().map(|o| Cow::Owned(json(o))),
        number(&i32::from(s.degraded)),
        number(&epoch),
    ];
    for (i, column) in columns.iter().enumerate() {
        if i > 0 {
            out.push('\t');
        }
        match column {
            Some(value) => copy_text(out, value),
            None => out.push_str("\\N"),
        }
    }
    out.push('\n');
}

/// Appends `value` escaped for `COPY`'s text format: a backslash, and the
/// tab, newline and carriage return that would end a column or a row.
fn copy_text(out: &mut String, value: &str) {
    for c in value.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '\t' => out.push_str("\\t"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            c => out.push(c),
        }
    }
}
