//! What the study tables hold, row by row.

use tandem_proto::v1;
use tandem_wire::study::Part;
use tandem_wire::timestamp_from_micros;

/// A stored study.
#[derive(Debug, Clone)]
pub struct StudyRow {
    /// Its definition.
    pub definition: v1::StudyDefinition,
    /// The salt of its recruitment-id hashes (never leaves the datastore).
    pub salt: String,
    /// When it was created (µs since the epoch).
    pub created_us: i64,
}

/// A stored participant.
#[derive(Debug, Clone, PartialEq)]
pub struct ParticipantRow {
    /// The code of their link.
    pub code: String,
    /// Their study.
    pub study: String,
    /// Enrolment order in the study.
    pub index: u32,
    /// The blocks' order they play.
    pub order: Vec<u32>,
    /// SHA-256 of the salt and the recruitment id, hex.
    pub recruitment_hash: Option<String>,
    /// When the code was made.
    pub created_us: i64,
    /// When they consented.
    pub consented_us: Option<i64>,
    /// When they finished.
    pub finished_us: Option<i64>,
    /// When they withdrew.
    pub withdrawn_us: Option<i64>,
}

/// One of a participant's trials: which episode it played.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EpisodeTrial {
    /// The trial.
    pub trial_id: String,
    /// The participant.
    pub code: String,
    /// The block (or the practice).
    pub block: Part,
    /// The episode.
    pub episode: u32,
    /// The outcome the datastore records for the trial's end (empty where
    /// it has none); `None` while the trial runs, or before its record is
    /// written.
    pub ended: Option<String>,
}

/// A questionnaire answer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AnswerRow {
    /// The participant.
    pub code: String,
    /// The block it is about (or the final questionnaire).
    pub block: Part,
    /// The item's id.
    pub item: String,
    /// The answer.
    pub answer: Answer,
    /// When it was given.
    pub answered_us: i64,
}

/// One item's answer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Answer {
    /// A scale's number.
    Scale(u32),
    /// A text item's text, a choice's option, or a JSON array of the
    /// options picked.
    Text(String),
}

/// Something a participant did, and when.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EventRow {
    /// The participant.
    pub code: String,
    /// When (µs since the epoch).
    pub time_us: i64,
    /// `enrolled`, `consented`, `trial_started`, `disconnected`,
    /// `resumed`, `answered`, `finished`.
    pub event: String,
    /// The block, where the event has one.
    pub block: Option<Part>,
    /// The episode, where the event has one.
    pub episode: Option<u32>,
    /// The trial, for `trial_started`.
    pub trial_id: Option<String>,
}

impl EventRow {
    /// An event without a block, episode or trial.
    pub fn of(code: &str, time_us: i64, event: &str) -> Self {
        Self {
            code: code.to_owned(),
            time_us,
            event: event.to_owned(),
            block: None,
            episode: None,
            trial_id: None,
        }
    }
}

impl StudyRow {
    /// The wire form, with the study's participant counts.
    pub fn to_proto(&self, participants: u32, finished: u32) -> v1::Study {
        v1::Study {
            definition: Some(self.definition.clone()),
            created: Some(timestamp_from_micros(self.created_us)),
            participants,
            finished,
        }
    }
}
