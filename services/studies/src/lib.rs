//! Studies (`tandem.v1.Studies`): the rules of a study — what a definition
//! may say, each episode's trial, the order a participant plays the blocks
//! in, where a participant is — participant codes, one participant's moves
//! at a time, the questionnaires' answers and the export. Studies are
//! stored in the datastore (`tandem_datastore::study`) and play their
//! trials through [`StudyTrials`]: in process ([`Local`]) or through an
//! Orchestrator over gRPC ([`Remote`]).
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
mod error;
mod export;
mod ledger;
mod moves;
mod preview;
mod rules;
mod service;
mod status;
mod trials;

pub use service::StudyService;
pub use trials::{Local, Remote, StudyTrials};
