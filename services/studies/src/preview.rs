//! Preview participants: a researcher tries a study as a participant would,
//! and nothing is recorded. What a stored participant keeps in the study
//! tables (the row, the episodes' trials, the answers) a preview keeps here,
//! in memory, under a code that says it is one; the rules that work out
//! where a participant is are the same for both.

use std::collections::HashMap;
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

use tandem_datastore::study::{Answer, AnswerRow, EpisodeTrial, ParticipantRow};
use tandem_wire::study::Part;

pub use tandem_wire::study::PREVIEW_PREFIX as PREFIX;

/// How long a preview with no move is kept.
const IDLE: Duration = Duration::from_secs(3600);

/// Whether `code` is a preview's.
pub fn is_preview(code: &str) -> bool {
    code.starts_with(PREFIX)
}

#[derive(Debug)]
struct Preview {
    row: ParticipantRow,
    trials: Vec<EpisodeTrial>,
    answers: Vec<AnswerRow>,
    moved: Instant,
}

/// The previews under way.
#[derive(Debug, Default)]
pub struct Previews {
    held: Mutex<HashMap<String, Preview>>,
}

impl Previews {
    /// Runs `f` on preview `code`, if it is held (and marks it moved).
    fn with<T>(&self, code: &str, f: impl FnOnce(&mut Preview) -> T) -> Option<T> {
        let mut held = self.held.lock().unwrap_or_else(PoisonError::into_inner);
        held.retain(|_, p| p.moved.elapsed() < IDLE);
        held.get_mut(code).map(|p| {
            p.moved = Instant::now();
            f(p)
        })
    }

    /// Holds a new preview participant.
    pub fn create(&self, row: ParticipantRow) {
        let mut held = self.held.lock().unwrap_or_else(PoisonError::into_inner);
        held.insert(
            row.code.clone(),
            Preview {
                row,
                trials: Vec::new(),
                answers: Vec::new(),
                moved: Instant::now(),
            },
        );
    }

    /// The preview's participant row.
    pub fn participant(&self, code: &str) -> Option<ParticipantRow> {
        self.with(code, |p| p.row.clone())
    }

    /// Its episodes' trials, oldest first.
    pub fn trials(&self, code: &str) -> Vec<EpisodeTrial> {
        self.with(code, |p| p.trials.clone()).unwrap_or_default()
    }

    /// Its answers.
    pub fn answers(&self, code: &str) -> Vec<AnswerRow> {
        self.with(code, |p| p.answers.clone()).unwrap_or_default()
    }

    /// Records its consent; whether it had not consented yet.
    pub fn consent(&self, code: &str, now_us: i64) -> bool {
        self.with(code, |p| p.row.consented_us.replace(now_us).is_none())
            .unwrap_or(false)
    }

    /// Records an episode's trial.
    pub fn started(&self, t: &EpisodeTrial) {
        self.with(&t.code, |p| p.trials.push(t.clone()));
    }

    /// Records a block's answers.
    pub fn answer(&self, code: &str, block: Part, given: &[(String, Answer)], now_us: i64) {
        self.with(code, |p| {
            p.answers
                .extend(given.iter().map(|(item, answer)| AnswerRow {
                    code: code.to_owned(),
                    block,
                    item: item.clone(),
                    answer: answer.clone(),
                    answered_us: now_us,
                }));
        });
    }

    /// Records its finish; whether this call did.
    pub fn finish(&self, code: &str, now_us: i64) -> bool {
        self.with(code, |p| p.row.finished_us.get_or_insert(now_us) == &now_us)
            .unwrap_or(false)
    }

    /// Records its withdrawal; whether this call did.
    pub fn withdraw(&self, code: &str, now_us: i64) -> bool {
        self.with(code, |p| p.row.withdrawn_us.replace(now_us).is_none())
            .unwrap_or(false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(code: &str) -> ParticipantRow {
        ParticipantRow {
            code: code.into(),
            study: "s".into(),
            index: 0,
            order: vec![0],
            recruitment_hash: None,
            created_us: 1,
            consented_us: None,
            finished_us: None,
            withdrawn_us: None,
        }
    }

    #[test]
    fn a_preview_keeps_its_moves_and_no_one_elses() {
        let previews = Previews::default();
        previews.create(row("preview-a"));
        assert!(is_preview("preview-a") && !is_preview("k7m2q9x4ab"));
        assert!(previews.consent("preview-a", 5));
        assert!(!previews.consent("preview-a", 6), "a second consent");
        let t = EpisodeTrial {
            trial_id: "t1".into(),
            code: "preview-a".into(),
            block: Part::Practice,
            episode: 0,
            ended: None,
        };
        previews.started(&t);
        previews.answer(
            "preview-a",
            Part::Block(0),
            &[("trust".into(), Answer::Scale(3))],
            7,
        );
        assert_eq!(previews.trials("preview-a"), vec![t]);
        assert_eq!(previews.answers("preview-a")[0].answer, Answer::Scale(3));
        assert!(previews.finish("preview-a", 9) && !previews.finish("preview-a", 10));
        assert_eq!(
            previews.participant("preview-a").unwrap().finished_us,
            Some(9)
        );
        assert!(previews.participant("preview-b").is_none());
        assert!(previews.trials("preview-b").is_empty());
        assert!(!previews.withdraw("preview-b", 1), "nobody to withdraw");
    }
}
