//! Deleting a study, with or without the trials its participants played.

use super::StudyStore;
use crate::DatastoreError;

impl StudyStore {
    /// Deletes study `name` in one transaction: its participants' answers,
    /// events and trial links, the participants, the definition; with
    /// `trials`, first the trials they played and those trials' steps.
    /// Returns how many participants and trials went; `None`, with nothing
    /// deleted, for an unknown study.
    ///
    /// # Errors
    /// The database's error.
    pub async fn delete_study(
        &self,
        name: &str,
        trials: bool,
    ) -> Result<Option<(u64, u64)>, DatastoreError> {
        let mut tx = self.pool.begin().await?;
        let mut deleted_trials = 0;
        if trials {
            sqlx::query(
                "DELETE FROM steps WHERE trial_id IN (SELECT trial_id FROM study_trials \
                 WHERE code IN (SELECT code FROM participants WHERE study = $1))",
            )
            .bind(name)
            .execute(&mut *tx)
            .await?;
            deleted_trials = sqlx::query(
                "DELETE FROM trials WHERE id IN (SELECT trial_id FROM study_trials \
                 WHERE code IN (SELECT code FROM participants WHERE study = $1))",
            )
            .bind(name)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        }
        for sql in [
            "DELETE FROM answers WHERE code IN (SELECT code FROM participants WHERE study = $1)",
            "DELETE FROM study_events WHERE code IN (SELECT code FROM participants WHERE study = $1)",
            "DELETE FROM study_trials WHERE code IN (SELECT code FROM participants WHERE study = $1)",
        ] {
            sqlx::query(sql).bind(name).execute(&mut *tx).await?;
        }
        let participants = sqlx::query("DELETE FROM participants WHERE study = $1")
            .bind(name)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        let studies = sqlx::query("DELETE FROM studies WHERE name = $1")
            .bind(name)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        if studies == 0 {
            // Dropped uncommitted: rolled back.
            return Ok(None);
        }
        tx.commit().await?;
        Ok(Some((participants, deleted_trials)))
    }
}
