//! The recording writes: new trials, their steps and their ends, one
//! transaction per batch.
//!
//! The two backends write steps the way each is fastest at. SQLite takes
//! multi-row `INSERT … VALUES` statements through sqlx's `Any` pool.
//! PostgreSQL gets a pool of its own, because `Any` binds no arrays: a whole
//! batch of steps is one `INSERT … SELECT * FROM UNNEST($1::text[], …)` with
//! one array per column (sqlx's advice for bulk inserts), so the server
//! parses and plans one statement of 19 parameters per batch instead of a
//! 1,216-parameter one per 64 rows.

use sqlx::AnyPool;
use sqlx::postgres::PgPool;

use super::error::DatastoreError;
use super::records::{StepRow, TrialEnd, TrialRow};
use super::store::json;

/// Where recording writes go.
#[derive(Debug, Clone)]
pub(super) enum Writer {
    /// The datastore's own `Any` pool (SQLite).
    Sqlite(AnyPool),
    /// A PostgreSQL pool beside the `Any` one, for array binds.
    Postgres(PgPool),
}

/// Step rows per multi-row `INSERT` on SQLite (19 parameters each, well
/// under SQLite's 32,766 bound parameters).
const ROWS_PER_INSERT: usize = 64;

/// The columns of a step row, in the order both inserts bind them.
const STEP_COLUMNS: &str = "trial_id, step, state_json, trees_json, human_action, agent_action, \
     executed_action, overridden, z1_json, r1, r2, reward, event, terminated, truncated, time_us, \
     after_json, options_json, degraded";
const STEP_PARAMS: usize = 19;

const INSERT_TRIAL: &str = "INSERT INTO trials (id, kind, human, agent_version, spec_json, \
     layout_json, started_us, ended_us, outcome, metrics_json) \
     VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)";

const END_TRIAL: &str =
    "UPDATE trials SET ended_us = $1, outcome = $2, metrics_json = $3, error = $4 WHERE id = $5";

/// One batch in one transaction on `$pool`: the trial rows, then the steps
/// by `$insert_steps(&mut tx, steps)`, then the ends. The same statements
/// and binds on either backend; only the pool's type differs.
macro_rules! write_batch {
    ($pool:expr, $trials:expr, $steps:expr, $ends:expr, $insert_steps:expr) => {{
        let mut tx = $pool.begin().await?;
        for t in $trials {
            sqlx::query(INSERT_TRIAL)
                .bind(&t.id)
                .bind(&t.kind)
                .bind(&t.human)
                .bind(&t.agent_version)
                .bind(&t.spec_json)
                .bind(json(&t.layout))
                .bind(t.started_us)
                .bind(t.ended_us)
                .bind(&t.outcome)
                .bind(t.metrics.as_ref().map(json))
                .execute(&mut *tx)
                .await
                .map_err(conflict_or)?;
        }
        $insert_steps(&mut tx, $steps).await?;
        for end in $ends {
            let done = sqlx::query(END_TRIAL)
                .bind(end.ended_us)
                .bind(&end.outcome)
                .bind(json(&end.metrics))
                .bind(Some(&end.error).filter(|e| !e.is_empty()))
                .bind(&end.id)
                .execute(&mut *tx)
                .await?;
            if done.rows_affected() == 0 {
                return Err(DatastoreError::UnknownTrial(end.id.clone()));
            }
        }
        tx.commit().await?;
        Ok(())
    }};
}

impl Writer {
    /// Writes one batch: all of it, or nothing.
    pub(super) async fn write(
        &self,
        trials: &[TrialRow],
        steps: &[StepRow],
        ends: &[TrialEnd],
    ) -> Result<(), DatastoreError> {
        match self {
            Writer::Sqlite(pool) => write_batch!(pool, trials, steps, ends, sqlite_steps),
            Writer::Postgres(pool) => write_batch!(pool, trials, steps, ends, postgres_steps),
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

/// SQLite: multi-row inserts of [`ROWS_PER_INSERT`] rows, then single rows
/// for the remainder, so the connection keeps two statement shapes prepared.
async fn sqlite_steps(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    steps: &[StepRow],
) -> Result<(), DatastoreError> {
    let mut chunks = steps.chunks_exact(ROWS_PER_INSERT);
    for rows in &mut chunks {
        sqlite_insert(tx, rows).await?;
    }
    for row in chunks.remainder() {
        sqlite_insert(tx, std::slice::from_ref(row)).await?;
    }
    Ok(())
}

/// One multi-row `INSERT` of `rows`, with positional `?` placeholders: with
/// numbered ones, binding looks every name up in a list as long as the
/// statement (quadratic in its rows).
async fn sqlite_insert(
    tx: &mut sqlx::Transaction<'_, sqlx::Any>,
    rows: &[StepRow],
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
            .bind(&s.event)
            .bind(i32::from(s.terminated))
            .bind(i32::from(s.truncated))
            .bind(s.time_us)
            .bind(s.after.as_ref().map(json))
            .bind(s.options.as_ref().map(json))
            .bind(i32::from(s.degraded));
    }
    query.execute(&mut **tx).await.map_err(conflict_or)?;
    Ok(())
}

/// PostgreSQL: every step of the batch in one statement, a column an array.
async fn postgres_steps(
    tx: &mut sqlx::Transaction<'_, sqlx::Postgres>,
    steps: &[StepRow],
) -> Result<(), DatastoreError> {
    if steps.is_empty() {
        return Ok(());
    }
    let sql = format!(
        "INSERT INTO steps ({STEP_COLUMNS}) SELECT * FROM UNNEST(\
         $1::text[], $2::int8[], $3::text[], $4::text[], $5::int4[], $6::int4[], $7::int4[], \
         $8::int4[], $9::text[], $10::int4[], $11::float8[], $12::float8[], $13::text[], \
         $14::int4[], $15::int4[], $16::int8[], $17::text[], $18::text[], $19::int4[])"
    );
    let column = |f: &dyn Fn(&StepRow) -> i32| steps.iter().map(f).collect::<Vec<i32>>();
    let text = |f: &dyn Fn(&StepRow) -> String| steps.iter().map(f).collect::<Vec<String>>();
    let maybe = |f: &dyn Fn(&StepRow) -> Option<String>| steps.iter().map(f).collect::<Vec<_>>();
    let real = |f: &dyn Fn(&StepRow) -> f64| steps.iter().map(f).collect::<Vec<f64>>();
    sqlx::query(sqlx::AssertSqlSafe(sql))
        .bind(text(&|s| s.trial_id.clone()))
        .bind(steps.iter().map(|s| i64::from(s.step)).collect::<Vec<_>>())
        .bind(text(&|s| json(&s.state)))
        .bind(text(&|s| json(&s.trees)))
        .bind(column(&|s| i32::from(s.human_action)))
        .bind(
            steps
                .iter()
                .map(|s| s.agent_action.map(i32::from))
                .collect::<Vec<_>>(),
        )
        .bind(column(&|s| i32::from(s.executed_action)))
        .bind(column(&|s| i32::from(s.overridden)))
        .bind(text(&|s| json(&s.z1)))
        .bind(column(&|s| s.r1))
        .bind(real(&|s| s.r2))
        .bind(real(&|s| s.reward))
        .bind(text(&|s| s.event.clone()))
        .bind(column(&|s| i32::from(s.terminated)))
        .bind(column(&|s| i32::from(s.truncated)))
        .bind(steps.iter().map(|s| s.time_us).collect::<Vec<_>>())
        .bind(maybe(&|s| s.after.as_ref().map(json)))
        .bind(maybe(&|s| s.options.as_ref().map(json)))
        .bind(column(&|s| i32::from(s.degraded)))
        .execute(&mut **tx)
        .await
        .map_err(conflict_or)?;
    Ok(())
}
