//! The study tables (`migrations/0007_studies.sql`) on the datastore's pool:
//! studies, participants, their episodes' trials, answers and events.

use std::collections::HashMap;

use sqlx::any::AnyRow;
use sqlx::{AnyPool, Row};
use tandem_proto::v1;
use tandem_wire::study::{Part, StudyJson};

use crate::{Datastore, DatastoreError, TrialRow, conflict_or, trial_from};

mod delete;
mod rows;

pub use rows::{Answer, AnswerRow, EpisodeTrial, EventRow, ParticipantRow, StudyRow};

fn count(row: &AnyRow, column: &str) -> Result<u32, DatastoreError> {
    let n: i64 = row
        .try_get::<i64, _>(column)
        .or_else(|_| row.try_get::<i32, _>(column).map(i64::from))?;
    u32::try_from(n).map_err(|_| DatastoreError::Corrupt(format!("{column} {n}")))
}

/// The part of the study `row`'s `column` numbers.
fn part(row: &AnyRow, column: &str) -> Result<Part, DatastoreError> {
    let n: i32 = row.try_get(column)?;
    Part::from_number(n).ok_or_else(|| DatastoreError::Corrupt(format!("{column} {n}")))
}

fn participant_from(row: &AnyRow) -> Result<ParticipantRow, DatastoreError> {
    let order: String = row.try_get("order_json")?;
    Ok(ParticipantRow {
        code: row.try_get("code")?,
        study: row.try_get("study")?,
        index: count(row, "idx")?,
        order: serde_json::from_str(&order)
            .map_err(|e| DatastoreError::Corrupt(format!("order: {e}")))?,
        recruitment_hash: row.try_get("recruitment_hash")?,
        created_us: row.try_get("created_us")?,
        consented_us: row.try_get("consented_us")?,
        finished_us: row.try_get("finished_us")?,
        withdrawn_us: row.try_get("withdrawn_us")?,
    })
}

fn study_from(row: &AnyRow) -> Result<StudyRow, DatastoreError> {
    let text: String = row.try_get("definition_json")?;
    let json: StudyJson =
        serde_json::from_str(&text).map_err(|e| DatastoreError::Corrupt(format!("study: {e}")))?;
    Ok(StudyRow {
        definition: v1::StudyDefinition::from(&json),
        salt: row.try_get("salt")?,
        created_us: row.try_get("created_us")?,
    })
}

/// The study tables of a datastore.
#[derive(Debug, Clone)]
pub struct StudyStore {
    pool: AnyPool,
}

impl StudyStore {
    /// The tables of `store`.
    pub fn new(store: &Datastore) -> Self {
        Self {
            pool: store.pool().clone(),
        }
    }

    async fn event(
        tx: &mut sqlx::Transaction<'_, sqlx::Any>,
        e: &EventRow,
    ) -> Result<(), DatastoreError> {
        sqlx::query(
            "INSERT INTO study_events (code, time_us, event, block, episode, trial_id) \
             VALUES ($1, $2, $3, $4, $5, $6)",
        )
        .bind(&e.code)
        .bind(e.time_us)
        .bind(&e.event)
        .bind(e.block.map(Part::number))
        .bind(e.episode.map(i64::from))
        .bind(&e.trial_id)
        .execute(&mut **tx)
        .await?;
        Ok(())
    }

    /// Runs `statement` and records `event` with it, in one transaction,
    /// if the statement changed a row: the event log says what happened,
    /// once. Whether it did.
    async fn changed(
        &self,
        statement: sqlx::query::Query<'_, sqlx::Any, sqlx::any::AnyArguments>,
        event: &EventRow,
    ) -> Result<bool, DatastoreError> {
        let mut tx = self.pool.begin().await?;
        let done = statement.execute(&mut *tx).await.map_err(conflict_or)?;
        let changed = done.rows_affected() > 0;
        if changed {
            Self::event(&mut tx, event).await?;
        }
        tx.commit().await?;
        Ok(changed)
    }

    /// The rows of `sql`, filtered by `$1`, a participant's code, and `$2`,
    /// a study, each where it is set.
    async fn whose(
        &self,
        sql: &'static str,
        code: Option<&str>,
        study: Option<&str>,
    ) -> Result<Vec<AnyRow>, DatastoreError> {
        Ok(sqlx::query(sql)
            .bind(code)
            .bind(study)
            .fetch_all(&self.pool)
            .await?)
    }

    /// Stores a new study.
    ///
    /// # Errors
    /// [`DatastoreError::Conflict`] for a name taken.
    pub async fn create(&self, study: &StudyRow) -> Result<(), DatastoreError> {
        let json = serde_json::to_string(&StudyJson::from(&study.definition))
            .map_err(|e| DatastoreError::Corrupt(e.to_string()))?;
        sqlx::query(
            "INSERT INTO studies (name, definition_json, salt, created_us) VALUES ($1, $2, $3, $4)",
        )
        .bind(&study.definition.name)
        .bind(json)
        .bind(&study.salt)
        .bind(study.created_us)
        .execute(&self.pool)
        .await
        .map_err(conflict_or)?;
        Ok(())
    }

    /// One study, if it exists.
    ///
    /// # Errors
    /// The database's error.
    pub async fn study(&self, name: &str) -> Result<Option<StudyRow>, DatastoreError> {
        sqlx::query("SELECT * FROM studies WHERE name = $1")
            .bind(name)
            .fetch_optional(&self.pool)
            .await?
            .as_ref()
            .map(study_from)
            .transpose()
    }

    /// Every study (or only the one named `only`), by name, with its
    /// participants and how many finished.
    ///
    /// # Errors
    /// The database's error.
    pub async fn studies(
        &self,
        only: Option<&str>,
    ) -> Result<Vec<(StudyRow, u32, u32)>, DatastoreError> {
        let rows = sqlx::query(
            "SELECT s.*, CAST(COUNT(p.code) AS BIGINT) AS n, \
             CAST(COUNT(p.finished_us) AS BIGINT) AS f \
             FROM studies s LEFT JOIN participants p ON p.study = s.name \
             WHERE ($1 IS NULL OR s.name = $1) \
             GROUP BY s.name, s.definition_json, s.salt, s.created_us ORDER BY s.name",
        )
        .bind(only)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| Ok((study_from(r)?, count(r, "n")?, count(r, "f")?)))
            .collect()
    }

    /// Enrols participants with `codes`, numbered after those there are;
    /// `order` gives each its blocks' order from its number.
    ///
    /// # Errors
    /// [`DatastoreError::Conflict`] for a code taken (or a concurrent
    /// enrolment).
    pub async fn enrol(
        &self,
        study: &str,
        codes: &[String],
        order: impl Fn(u32) -> Vec<u32>,
        now_us: i64,
    ) -> Result<Vec<ParticipantRow>, DatastoreError> {
        let mut tx = self.pool.begin().await?;
        let next: i64 = sqlx::query_scalar(
            "SELECT CAST(COALESCE(MAX(idx) + 1, 0) AS BIGINT) FROM participants WHERE study = $1",
        )
        .bind(study)
        .fetch_one(&mut *tx)
        .await?;
        let mut rows = Vec::new();
        for (i, code) in codes.iter().enumerate() {
            let index = u32::try_from(next + i as i64)
                .map_err(|_| DatastoreError::Corrupt("participant index".into()))?;
            let row = ParticipantRow {
                code: code.clone(),
                study: study.to_owned(),
                index,
                order: order(index),
                recruitment_hash: None,
                created_us: now_us,
                consented_us: None,
                finished_us: None,
                withdrawn_us: None,
            };
            sqlx::query(
                "INSERT INTO participants (code, study, idx, order_json, created_us) \
                 VALUES ($1, $2, $3, $4, $5)",
            )
            .bind(&row.code)
            .bind(study)
            .bind(i64::from(index))
            .bind(serde_json::to_string(&row.order).unwrap_or_default())
            .bind(now_us)
            .execute(&mut *tx)
            .await
            .map_err(conflict_or)?;
            Self::event(&mut tx, &EventRow::of(code, now_us, "enrolled")).await?;
            rows.push(row);
        }
        tx.commit().await?;
        Ok(rows)
    }

    /// A participant, if the code is one.
    ///
    /// # Errors
    /// The database's error.
    pub async fn participant(&self, code: &str) -> Result<Option<ParticipantRow>, DatastoreError> {
        sqlx::query("SELECT * FROM participants WHERE code = $1")
            .bind(code)
            .fetch_optional(&self.pool)
            .await?
            .as_ref()
            .map(participant_from)
            .transpose()
    }

    /// A study's participants in enrolment order.
    ///
    /// # Errors
    /// The database's error.
    pub async fn participants(&self, study: &str) -> Result<Vec<ParticipantRow>, DatastoreError> {
        let rows = sqlx::query("SELECT * FROM participants WHERE study = $1 ORDER BY idx")
            .bind(study)
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(participant_from).collect()
    }

    /// Records the consent (and the recruitment id's hash), once.
    ///
    /// # Errors
    /// The database's error.
    pub async fn consent(
        &self,
        code: &str,
        recruitment_hash: Option<&str>,
        now_us: i64,
    ) -> Result<(), DatastoreError> {
        let update = sqlx::query(
            "UPDATE participants SET consented_us = $1, recruitment_hash = $2 \
             WHERE code = $3 AND consented_us IS NULL",
        )
        .bind(now_us)
        .bind(recruitment_hash)
        .bind(code);
        self.changed(update, &EventRow::of(code, now_us, "consented"))
            .await?;
        Ok(())
    }

    /// Records that `t` plays its episode.
    ///
    /// # Errors
    /// The database's error.
    pub async fn started(&self, t: &EpisodeTrial, now_us: i64) -> Result<(), DatastoreError> {
        let insert = sqlx::query(
            "INSERT INTO study_trials (trial_id, code, block, episode, started_us) \
             VALUES ($1, $2, $3, $4, $5)",
        )
        .bind(&t.trial_id)
        .bind(&t.code)
        .bind(t.block.number())
        .bind(i64::from(t.episode))
        .bind(now_us);
        let event = EventRow {
            block: Some(t.block),
            episode: Some(t.episode),
            trial_id: Some(t.trial_id.clone()),
            ..EventRow::of(&t.code, now_us, "trial_started")
        };
        self.changed(insert, &event).await?;
        Ok(())
    }

    /// Notes that participant `t.code`'s page left their running trial `t`
    /// (`disconnected`) or came back to it (`resumed`, only after a
    /// `disconnected`: the first join is the trial's `trial_started`). A
    /// note that repeats the last one is not recorded again. Whether one was.
    ///
    /// # Errors
    /// The database's error.
    pub async fn presence(
        &self,
        t: &EpisodeTrial,
        connected: bool,
        now_us: i64,
    ) -> Result<bool, DatastoreError> {
        let mut tx = self.pool.begin().await?;
        let last: Option<String> = sqlx::query_scalar(
            "SELECT event FROM study_events WHERE code = $1 AND trial_id = $2 \
             AND event IN ('disconnected', 'resumed') ORDER BY time_us DESC LIMIT 1",
        )
        .bind(&t.code)
        .bind(&t.trial_id)
        .fetch_optional(&mut *tx)
        .await?;
        let event = match (connected, last.as_deref()) {
            (false, Some("disconnected")) | (true, None | Some("resumed")) => None,
            (false, _) => Some("disconnected"),
            (true, _) => Some("resumed"),
        };
        if let Some(event) = event {
            let row = EventRow {
                block: Some(t.block),
                episode: Some(t.episode),
                trial_id: Some(t.trial_id.clone()),
                ..EventRow::of(&t.code, now_us, event)
            };
            Self::event(&mut tx, &row).await?;
        }
        tx.commit().await?;
        Ok(event.is_some())
    }

    /// The trials of participant `code` (or of every participant of
    /// `study`), oldest first, each with its end as the trials table
    /// records it.
    ///
    /// # Errors
    /// The database's error.
    pub async fn episode_trials(
        &self,
        code: Option<&str>,
        study: Option<&str>,
    ) -> Result<Vec<EpisodeTrial>, DatastoreError> {
        let rows = self
            .whose(
                "SELECT t.*, CASE WHEN r.ended_us IS NULL THEN NULL \
                 ELSE COALESCE(r.outcome, '') END AS ended \
                 FROM study_trials t JOIN participants p ON p.code = t.code \
                 LEFT JOIN trials r ON r.id = t.trial_id \
                 WHERE ($1 IS NULL OR t.code = $1) AND ($2 IS NULL OR p.study = $2) \
                 ORDER BY t.started_us, t.trial_id",
                code,
                study,
            )
            .await?;
        rows.iter()
            .map(|r| {
                Ok(EpisodeTrial {
                    trial_id: r.try_get("trial_id")?,
                    code: r.try_get("code")?,
                    block: part(r, "block")?,
                    episode: count(r, "episode")?,
                    ended: r.try_get("ended")?,
                })
            })
            .collect()
    }

    /// The datastore's records of `study`'s trials, by trial id, in one
    /// query; a trial that was started but never recorded has none.
    ///
    /// # Errors
    /// The database's error, or [`DatastoreError::Corrupt`].
    pub async fn trial_records(
        &self,
        study: &str,
    ) -> Result<HashMap<String, TrialRow>, DatastoreError> {
        let rows = sqlx::query(
            "SELECT r.* FROM study_trials t JOIN participants p ON p.code = t.code \
             JOIN trials r ON r.id = t.trial_id WHERE p.study = $1",
        )
        .bind(study)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| trial_from(r).map(|t| (t.id.clone(), t)))
            .collect()
    }

    /// Records a block's answers.
    ///
    /// # Errors
    /// [`DatastoreError::Conflict`] for a block answered already.
    pub async fn answer(
        &self,
        code: &str,
        block: Part,
        answers: &[(String, Answer)],
        now_us: i64,
    ) -> Result<(), DatastoreError> {
        let mut tx = self.pool.begin().await?;
        for (item, answer) in answers {
            let (value, text) = match answer {
                Answer::Scale(n) => (i64::from(*n), None),
                Answer::Text(t) => (0, Some(t.as_str())),
            };
            sqlx::query(
                "INSERT INTO answers (code, block, item, value, text, answered_us) \
                 VALUES ($1, $2, $3, $4, $5, $6)",
            )
            .bind(code)
            .bind(block.number())
            .bind(item)
            .bind(value)
            .bind(text)
            .bind(now_us)
            .execute(&mut *tx)
            .await
            .map_err(conflict_or)?;
        }
        let event = EventRow {
            block: Some(block),
            ..EventRow::of(code, now_us, "answered")
        };
        Self::event(&mut tx, &event).await?;
        tx.commit().await?;
        Ok(())
    }

    /// Records a withdrawal, once: whether this call did.
    ///
    /// # Errors
    /// The database's error.
    pub async fn withdraw(&self, code: &str, now_us: i64) -> Result<bool, DatastoreError> {
        let update = sqlx::query(
            "UPDATE participants SET withdrawn_us = $1 WHERE code = $2 AND withdrawn_us IS NULL",
        )
        .bind(now_us)
        .bind(code);
        self.changed(update, &EventRow::of(code, now_us, "withdrew"))
            .await
    }

    /// Records the finish, once: whether this call did.
    ///
    /// # Errors
    /// The database's error.
    pub async fn finish(&self, code: &str, now_us: i64) -> Result<bool, DatastoreError> {
        let update = sqlx::query(
            "UPDATE participants SET finished_us = $1 WHERE code = $2 AND finished_us IS NULL",
        )
        .bind(now_us)
        .bind(code);
        self.changed(update, &EventRow::of(code, now_us, "finished"))
            .await
    }

    /// The answers of participant `code` (or of every participant of
    /// `study`), by participant, block and item.
    ///
    /// # Errors
    /// The database's error.
    pub async fn answers(
        &self,
        code: Option<&str>,
        study: Option<&str>,
    ) -> Result<Vec<AnswerRow>, DatastoreError> {
        let rows = self
            .whose(
                "SELECT a.* FROM answers a JOIN participants p ON p.code = a.code \
                 WHERE ($1 IS NULL OR a.code = $1) AND ($2 IS NULL OR p.study = $2) \
                 ORDER BY p.idx, a.answered_us, a.item",
                code,
                study,
            )
            .await?;
        rows.iter()
            .map(|r| {
                let text: Option<String> = r.try_get("text")?;
                Ok(AnswerRow {
                    code: r.try_get("code")?,
                    block: part(r, "block")?,
                    item: r.try_get("item")?,
                    answer: match text {
                        Some(t) => Answer::Text(t),
                        None => Answer::Scale(count(r, "value")?),
                    },
                    answered_us: r.try_get("answered_us")?,
                })
            })
            .collect()
    }

    /// Every event of a study's participants, by participant and time.
    ///
    /// # Errors
    /// The database's error.
    pub async fn events(&self, study: &str) -> Result<Vec<EventRow>, DatastoreError> {
        let rows = sqlx::query(
            "SELECT e.* FROM study_events e JOIN participants p ON p.code = e.code \
             WHERE p.study = $1 ORDER BY p.idx, e.time_us",
        )
        .bind(study)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                let episode: Option<i32> = r.try_get("episode")?;
                let block: Option<i32> = r.try_get("block")?;
                Ok(EventRow {
                    code: r.try_get("code")?,
                    time_us: r.try_get("time_us")?,
                    event: r.try_get("event")?,
                    block: match block {
                        Some(_) => Some(part(r, "block")?),
                        None => None,
                    },
                    episode: episode.and_then(|e| u32::try_from(e).ok()),
                    trial_id: r.try_get("trial_id")?,
                })
            })
            .collect()
    }
}
