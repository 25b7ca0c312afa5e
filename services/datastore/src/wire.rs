//! A recorded step's wire form, and the clock the datastore's rows keep
//! (microseconds since the Unix epoch).

use std::time::{SystemTime, UNIX_EPOCH};

use tandem_proto::v1;
use tandem_wire::{observation_to_wire, options_to_wire, timestamp_from_micros};

use crate::records::StepRow;

/// Microseconds since the Unix epoch, now.
pub fn now_us() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_micros()).unwrap_or(i64::MAX))
}

fn action_to_wire(index: i8) -> v1::Action {
    tandem_proto::action_from_index(i64::from(index)).unwrap_or_default()
}

/// The wire form of a recorded step.
pub fn step_to_wire(s: &StepRow) -> v1::Step {
    v1::Step {
        trial_id: s.trial_id.clone(),
        step: s.step,
        state: Some(observation_to_wire(&s.state)),
        trees: s.trees.iter().map(|&t| u32::from(t)).collect(),
        human_action: action_to_wire(s.human_action) as i32,
        agent_action: s
            .agent_action
            .map_or(v1::Action::Unspecified, action_to_wire) as i32,
        executed_action: action_to_wire(s.executed_action) as i32,
        overridden: s.overridden,
        z1: s.z1.clone(),
        r1: s.r1,
        r2: s.r2,
        reward: s.reward,
        event: s.event as i32,
        terminated: s.terminated,
        truncated: s.truncated,
        time: Some(timestamp_from_micros(s.time_us)),
        after: s.after.as_ref().map(observation_to_wire),
        options: s.options.as_ref().map(options_to_wire),
        degraded: s.degraded,
    }
}
