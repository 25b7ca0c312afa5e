//! Between the wire types of `tandem.v1` and the environment's own.

use std::time::{SystemTime, UNIX_EPOCH};

use prost_types::Timestamp;
use tandem_env::{EpisodeMetrics, Observation, Operation, OptionStep};
use tandem_proto::names::from_name;
use tandem_proto::v1;
use tonic::Status;

use crate::datastore::StepRow;

/// Microseconds since the Unix epoch, now.
pub fn now_us() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_micros()).unwrap_or(i64::MAX))
}

/// A timestamp from microseconds since the epoch.
pub fn timestamp(us: i64) -> Timestamp {
    Timestamp {
        seconds: us.div_euclid(1_000_000),
        nanos: (us.rem_euclid(1_000_000) * 1000) as i32,
    }
}

/// Microseconds since the epoch of a timestamp.
pub fn micros(t: &Timestamp) -> i64 {
    t.seconds
        .saturating_mul(1_000_000)
        .saturating_add(i64::from(t.nanos) / 1000)
}

/// Largest page of a `List…` call.
pub const MAX_PAGE: usize = 1000;

/// A `List…` page from its request fields: the offset the token encodes
/// and the page size (0 and anything over [`MAX_PAGE`] mean [`MAX_PAGE`]).
///
/// # Errors
/// INVALID_ARGUMENT for a token this service did not give.
pub fn page(token: &str, size: u32) -> Result<(usize, usize), Status> {
    let offset = if token.is_empty() {
        0
    } else {
        token
            .parse()
            .map_err(|_| Status::invalid_argument("page_token is not one this service gave"))?
    };
    let size = match size as usize {
        0 => MAX_PAGE,
        n => n.min(MAX_PAGE),
    };
    Ok((offset, size))
}

/// The wire form of an observation.
pub fn observation_to_proto(o: &Observation) -> v1::Observation {
    v1::Observation {
        sector: u32::from(o.pos[0]),
        ring: u32::from(o.pos[1]),
        payload: u32::from(o.payload),
        s3: o.s3.iter().map(|&v| i32::from(v)).collect(),
    }
}

/// The wire enum of an event name (`StepRow::event`).
pub fn event_to_proto(name: &str) -> v1::Event {
    from_name(name)
}

fn small_to_proto(index: i8) -> v1::Action {
    tandem_proto::action_from_index(i64::from(index)).unwrap_or_default()
}

/// The wire form of a recorded step.
pub fn step_to_proto(s: &StepRow) -> v1::Step {
    v1::Step {
        trial_id: s.trial_id.clone(),
        step: s.step,
        state: Some(observation_to_proto(&s.state)),
        trees: s.trees.iter().map(|&t| u32::from(t)).collect(),
        human_action: small_to_proto(s.human_action) as i32,
        agent_action: s
            .agent_action
            .map_or(v1::Action::Unspecified, small_to_proto) as i32,
        executed_action: small_to_proto(s.executed_action) as i32,
        overridden: s.overridden,
        z1: s.z1.clone(),
        r1: s.r1,
        r2: s.r2,
        reward: s.reward,
        event: event_to_proto(&s.event) as i32,
        terminated: s.terminated,
        truncated: s.truncated,
        time: Some(timestamp(s.time_us)),
        after: s.after.as_ref().map(observation_to_proto),
        options: s.options.as_ref().map(options_to_proto),
        degraded: s.degraded,
    }
}

/// The wire form of a step's options.
pub fn options_to_proto(o: &OptionStep) -> v1::StepOptions {
    let (operation, trees) = match o.operation {
        Operation::None => (v1::Operation::None, 0),
        Operation::Cut { trees } => (v1::Operation::Cut, trees),
        Operation::Deposit { trees } => (v1::Operation::Deposit, trees),
    };
    v1::StepOptions {
        motion_s: o.motion_s,
        operation: operation as i32,
        operation_trees: u32::from(trees),
        operation_s: o.operation_s,
    }
}

/// The wire form of episode metrics.
pub fn metrics_to_proto(m: &EpisodeMetrics) -> v1::EpisodeMetrics {
    v1::EpisodeMetrics {
        steps: m.steps,
        ha_interactions: m.ha_interactions,
        aa_followed: m.aa_followed,
        r#return: m.return_,
        success: m.success,
        machine_time_s: m.machine_time_s,
        score: m.score,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_round_trip_including_before_the_epoch() {
        for us in [0, 1, 999_999, 1_765_000_000_123_456, -1, -1_500_000] {
            let t = timestamp(us);
            assert!((0..1_000_000_000).contains(&t.nanos));
            assert_eq!(micros(&t), us);
        }
    }

    #[test]
    fn pages_default_to_the_largest_and_refuse_foreign_tokens() {
        assert_eq!(page("", 0).unwrap(), (0, MAX_PAGE));
        assert_eq!(page("40", 20).unwrap(), (40, 20));
        assert_eq!(page("", 5000).unwrap(), (0, MAX_PAGE));
        let err = page("abc", 10).unwrap_err();
        assert_eq!(err.code(), tonic::Code::InvalidArgument);
    }
}
