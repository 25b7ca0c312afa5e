//! Ending the trials whose orchestrator stopped without ending them.

use tandem_proto::v1;

use super::error::DatastoreError;
use super::records::StepRow;
use super::rows::{enum_text, json, step_from};

/// The error recorded with an interrupted trial.
const INTERRUPTED: &str = "its orchestrator stopped without ending it (a crash?)";

/// [`Datastore::interrupt`] on `conn` (inside a lease's transaction), the
/// ends stamped with `epoch`, the interrupter's.
pub(super) async fn interrupt_on(
    conn: &mut sqlx::AnyConnection,
    ids: &[String],
    ended_us: i64,
    epoch: i64,
) -> Result<(), DatastoreError> {
    for id in ids {
        let rows = sqlx::query("SELECT * FROM steps WHERE trial_id = $1 ORDER BY step")
            .bind(id)
            .fetch_all(&mut *conn)
            .await?;
        let steps = rows.iter().map(step_from).collect::<Result<Vec<_>, _>>()?;
        // Never before its last recorded step: the interrupter's clock was
        // read before its transaction could wait out the owner's last
        // batch (the fence lets that one commit first), and a trial does
        // not end before a step it holds.
        let last = steps.iter().map(|s| s.time_us).max();
        let ended_us = last.map_or(ended_us, |last| last.max(ended_us));
        sqlx::query(
            "UPDATE trials SET ended_us = $1, outcome = $2, metrics_json = $3, error = $4, \
             end_epoch = $5, ends = ends + 1 WHERE id = $6 AND ended_us IS NULL",
        )
        .bind(ended_us)
        .bind(enum_text(v1::TrialOutcome::Interrupted))
        .bind(json(&StepRow::metrics(&steps)))
        .bind(INTERRUPTED)
        .bind(epoch)
        .bind(id)
        .execute(&mut *conn)
        .await?;
    }
    Ok(())
}
