//! The API's enums as people read them, from prost's `as_str_name`:
//! `EVENT_TREE_CUT` → `tree_cut`, `TRIAL_STATE_WAITING_FOR_HUMAN` →
//! `waiting_for_human`. One rule for every enum the commands print.

use tandem_proto::v1;

/// `name` without its enum's `prefix`, in lower case; `fallback` for the
/// unspecified value or a number this build does not know.
fn short(name: Option<&str>, prefix: &str, fallback: &'static str) -> String {
    match name.and_then(|n| n.strip_prefix(prefix)) {
        Some("UNSPECIFIED") | None => fallback.to_owned(),
        Some(rest) => rest.to_ascii_lowercase(),
    }
}

/// A trial's state.
pub fn state(state: i32) -> String {
    let name = v1::TrialState::try_from(state).ok();
    short(name.map(|s| s.as_str_name()), "TRIAL_STATE_", "?")
}

/// A trial's outcome (empty while it runs).
pub fn outcome(outcome: i32) -> String {
    let name = v1::TrialOutcome::try_from(outcome).ok();
    short(name.map(|o| o.as_str_name()), "TRIAL_OUTCOME_", "")
}

/// An action (`-` for none).
pub fn action(action: i32) -> String {
    let name = v1::Action::try_from(action).ok();
    short(name.map(|a| a.as_str_name()), "ACTION_", "-")
}

/// A step's event.
pub fn event(event: i32) -> String {
    let name = v1::Event::try_from(event).ok();
    short(name.map(|e| e.as_str_name()), "EVENT_", "?")
}

/// A recorded trial's kind.
pub fn kind(kind: i32) -> String {
    let name = v1::TrialKind::try_from(kind).ok();
    short(name.map(|k| k.as_str_name()), "TRIAL_KIND_", "?")
}

/// A job's state.
pub fn job_state(state: i32) -> String {
    let name = v1::JobState::try_from(state).ok();
    short(name.map(|s| s.as_str_name()), "JOB_STATE_", "?")
}

/// A job's stage.
pub fn stage(stage: i32) -> String {
    let name = v1::Stage::try_from(stage).ok();
    short(name.map(|s| s.as_str_name()), "STAGE_", "?")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_drop_the_prefix_and_fall_back_for_unknown_values() {
        assert_eq!(
            state(v1::TrialState::WaitingForHuman as i32),
            "waiting_for_human"
        );
        assert_eq!(outcome(v1::TrialOutcome::Goal as i32), "goal");
        assert_eq!(outcome(0), "");
        assert_eq!(action(v1::Action::Back as i32), "back");
        assert_eq!(action(0), "-");
        assert_eq!(event(9999), "?");
        assert_eq!(job_state(v1::JobState::Succeeded as i32), "succeeded");
        assert_eq!(stage(v1::Stage::Pretrain as i32), "pretrain");
        assert_eq!(kind(v1::TrialKind::Manual as i32), "manual");
    }
}
