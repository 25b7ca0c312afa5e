//! Studies: the rules of a study, apart from where they are stored
//! (`tandem_datastore::study`) and served ([`service`]).
//!
//! A participant's place is never stored: it is worked out, each time, from
//! what is (consent, the trials of each episode and how they ended, the
//! answers), so a participant who closes the tab resumes exactly where the
//! datastore says they are, on any orchestrator sharing it. An episode is
//! played when one of its trials ended by the rules (goal, trapped,
//! truncated); one that was stopped or interrupted (a closed tab abandoned,
//! a crash) is played again on a fresh trial.

mod answers;
mod codes;
mod export;
mod ledger;
mod moves;
mod preview;
mod rules;
mod service;

pub use service::StudyService;
