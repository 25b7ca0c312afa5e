//! Where one participant's moves are kept: the study tables for a
//! participant, the orchestrator's memory for a preview
//! ([`super::preview`]). The service asks the ledger of a code and applies
//! the same rules to either; this is the one place that tells them apart.

use tandem_datastore::DatastoreError;
use tandem_datastore::study::{Answer, AnswerRow, EpisodeTrial, ParticipantRow, StudyStore};

use tandem_wire::study::Part;

use super::preview::{Previews, is_preview};

/// One participant's record keeper.
#[derive(Clone, Copy)]
pub enum Ledger<'a> {
    /// A participant of the datastore.
    Stored(&'a StudyStore),
    /// A preview, in memory.
    Preview(&'a Previews),
}

impl<'a> Ledger<'a> {
    /// The ledger of participant `code`.
    pub fn of(code: &str, store: &'a StudyStore, previews: &'a Previews) -> Self {
        if is_preview(code) {
            Self::Preview(previews)
        } else {
            Self::Stored(store)
        }
    }

    /// The participant's row, if there is one.
    pub async fn participant(self, code: &str) -> Result<Option<ParticipantRow>, DatastoreError> {
        match self {
            Self::Stored(s) => s.participant(code).await,
            Self::Preview(p) => Ok(p.participant(code)),
        }
    }

    /// Their episodes' trials, oldest first.
    pub async fn trials(self, code: &str) -> Result<Vec<EpisodeTrial>, DatastoreError> {
        match self {
            Self::Stored(s) => s.episode_trials(Some(code), None).await,
            Self::Preview(p) => Ok(p.trials(code)),
        }
    }

    /// Their answers.
    pub async fn answers(self, code: &str) -> Result<Vec<AnswerRow>, DatastoreError> {
        match self {
            Self::Stored(s) => s.answers(Some(code), None).await,
            Self::Preview(p) => Ok(p.answers(code)),
        }
    }

    /// Records the consent (a preview keeps no recruitment id).
    pub async fn consent(
        self,
        code: &str,
        recruitment_hash: Option<&str>,
        now_us: i64,
    ) -> Result<(), DatastoreError> {
        match self {
            Self::Stored(s) => s.consent(code, recruitment_hash, now_us).await,
            Self::Preview(p) => {
                p.consent(code, now_us);
                Ok(())
            }
        }
    }

    /// Records an episode's trial.
    pub async fn started(self, t: &EpisodeTrial, now_us: i64) -> Result<(), DatastoreError> {
        match self {
            Self::Stored(s) => s.started(t, now_us).await,
            Self::Preview(p) => {
                p.started(t);
                Ok(())
            }
        }
    }

    /// Records a block's answers.
    pub async fn answer(
        self,
        code: &str,
        block: Part,
        given: &[(String, Answer)],
        now_us: i64,
    ) -> Result<(), DatastoreError> {
        match self {
            Self::Stored(s) => s.answer(code, block, given, now_us).await,
            Self::Preview(p) => {
                p.answer(code, block, given, now_us);
                Ok(())
            }
        }
    }

    /// Records the finish, once; whether this call did.
    pub async fn finish(self, code: &str, now_us: i64) -> Result<bool, DatastoreError> {
        match self {
            Self::Stored(s) => s.finish(code, now_us).await,
            Self::Preview(p) => Ok(p.finish(code, now_us)),
        }
    }

    /// Records a withdrawal, once; whether this call did.
    pub async fn withdraw(self, code: &str, now_us: i64) -> Result<bool, DatastoreError> {
        match self {
            Self::Stored(s) => s.withdraw(code, now_us).await,
            Self::Preview(p) => Ok(p.withdraw(code, now_us)),
        }
    }

    /// Notes a page leaving or rejoining the trial (a preview keeps no
    /// events); whether an event was recorded.
    pub async fn presence(
        self,
        t: &EpisodeTrial,
        connected: bool,
        now_us: i64,
    ) -> Result<bool, DatastoreError> {
        match self {
            Self::Stored(s) => s.presence(t, connected, now_us).await,
            Self::Preview(_) => Ok(false),
        }
    }
}
