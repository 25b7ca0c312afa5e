//! One rule for the names of the API's enums wherever people or JSON read
//! them: prost's `as_str_name` without the enum's prefix, in lower case
//! (`EVENT_OUT_OF_BOUNDS` → `out_of_bounds`, `TRIAL_STATE_WAITING_FOR_HUMAN`
//! → `waiting_for_human`), and the empty string for `*_UNSPECIFIED` or a
//! number this build does not know. [`from_name`] reads a name back.

use crate::v1;

/// An enum of `tandem.v1` with its values' prefix.
pub trait WireEnum: Sized + Copy + TryFrom<i32> + 'static {
    /// The prefix every value's proto name starts with, e.g. `EVENT_`.
    const PREFIX: &'static str;
    /// Every value, `*_UNSPECIFIED` first.
    const ALL: &'static [Self];
    /// The value's proto name (prost's `as_str_name`).
    fn proto_name(self) -> &'static str;
}

macro_rules! wire_enum {
    ($($t:ident => $prefix:literal [$($v:ident),+]),+ $(,)?) => {$(
        impl WireEnum for v1::$t {
            const PREFIX: &'static str = $prefix;
            const ALL: &'static [Self] = &[$(v1::$t::$v),+];
            fn proto_name(self) -> &'static str {
                self.as_str_name()
            }
        }
    )+};
}

wire_enum! {
    Action => "ACTION_" [Unspecified, Left, Right, Front, Back],
    Event => "EVENT_" [Unspecified, Move, Cut, Store, Goal, OutOfBounds, Collision, Trapped, Idle],
    TrialState => "TRIAL_STATE_" [Unspecified, WaitingForHuman, Running, Ended],
    TrialOutcome => "TRIAL_OUTCOME_" [Unspecified, Goal, Trapped, Truncated, Terminated, Interrupted],
    TrialKind => "TRIAL_KIND_" [Unspecified, Manual, Shared, Autonomous],
    Stage => "STAGE_" [Unspecified, Pretrain, Cvae, Shared, Eval],
    JobState => "JOB_STATE_" [Unspecified, Queued, Running, Succeeded, Failed, Cancelled],
    Operation => "OPERATION_" [Unspecified, None, Cut, Deposit],
    Fallback => "FALLBACK_" [Unspecified, Human, Hold, Planner],
    AgentRule => "AGENT_RULE_" [Unspecified, Guarded, Blocked, Greedy],
    StudyMode => "STUDY_MODE_" [Unspecified, Manual, Shared, Watch],
    ParticipantStage => "PARTICIPANT_STAGE_" [Unspecified, Consent, Practice, Block, Questionnaire, Finished, Withdrawn],
    ItemKind => "ITEM_KIND_" [Unspecified, Scale, Text, Choice, Choices],
    ExportFormat => "EXPORT_FORMAT_" [Unspecified, Csv, Jsonl],
    VersionEventKind => "VERSION_EVENT_KIND_" [Unspecified, Published, Promoted, Forced, Refused, RolledBack],
}

/// The short name of `value` (empty for `*_UNSPECIFIED`).
pub fn name<E: WireEnum>(value: E) -> String {
    let full = value.proto_name();
    match full.strip_prefix(E::PREFIX) {
        Some("UNSPECIFIED") | None => String::new(),
        Some(rest) => rest.to_ascii_lowercase(),
    }
}

/// The short name of the wire number `value` of `E` (empty for
/// unspecified or unknown numbers).
pub fn name_of<E: WireEnum>(value: i32) -> String {
    E::try_from(value).map_or_else(|_| String::new(), name)
}

/// The value whose short name is `name` (`*_UNSPECIFIED` for any other).
pub fn from_name<E: WireEnum>(name: &str) -> E {
    E::ALL
        .iter()
        .copied()
        .find(|&v| !name.is_empty() && self::name(v) == name)
        .unwrap_or(E::ALL[0])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<E: WireEnum + PartialEq + std::fmt::Debug>() {
        // ALL lists every value the generated enum has.
        for i in 0..64 {
            if let Ok(v) = E::try_from(i) {
                assert!(E::ALL.contains(&v), "{v:?} is missing from ALL");
            }
        }
        for &v in &E::ALL[1..] {
            let n = name(v);
            assert!(!n.is_empty() && n == n.to_ascii_lowercase(), "{v:?}: {n}");
            assert_eq!(from_name::<E>(&n), v);
        }
        assert_eq!(name(E::ALL[0]), "");
        assert_eq!(from_name::<E>("no such name"), E::ALL[0]);
    }

    #[test]
    fn every_name_reads_back_and_unspecified_is_empty() {
        round_trip::<v1::Action>();
        round_trip::<v1::Event>();
        round_trip::<v1::Fallback>();
        round_trip::<v1::AgentRule>();
        round_trip::<v1::TrialState>();
        round_trip::<v1::TrialOutcome>();
        round_trip::<v1::TrialKind>();
        round_trip::<v1::Stage>();
        round_trip::<v1::JobState>();
        round_trip::<v1::VersionEventKind>();
    }

    #[test]
    fn names_are_the_proto_names_without_their_prefix() {
        assert_eq!(name(v1::Event::OutOfBounds), "out_of_bounds");
        assert_eq!(name(v1::TrialState::WaitingForHuman), "waiting_for_human");
        assert_eq!(name_of::<v1::Stage>(v1::Stage::Cvae as i32), "cvae");
        assert_eq!(name_of::<v1::Event>(9999), "");
    }
}
