//! Conversions between the environment's types (and JSON settings) and
//! their wire forms, in one place for every service and client.

use tandem_env::human::Preset;
use tandem_env::{
    Action, ConfigError, EpisodeMetrics, Event, GridConfig, GuardRule, HumanAction, Observation,
    Operation, OptionStep, R1Scale,
};

use tandem_proto::v1;

/// The wire form of a grid configuration, every field set.
pub fn grid_to_wire(g: &GridConfig) -> v1::GridConfig {
    v1::GridConfig {
        n_c: Some(u32::from(g.n_c)),
        n_r: Some(u32::from(g.n_r)),
        p_max: Some(u32::from(g.p_max)),
        wrap: Some(g.wrap),
        max_steps: Some(g.max_steps),
    }
}

/// Why a wire message does not convert to the environment's types. Each
/// service maps it to its gRPC status in one place.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// A grid field does not fit the environment's integer type.
    #[error("grid.{field} {value} is too large")]
    TooLarge {
        /// The field, e.g. `n_c`.
        field: &'static str,
        /// The value sent.
        value: u32,
    },
    /// The grid's fields do not make a valid grid.
    #[error("grid: {0}")]
    Grid(#[from] ConfigError),
}

/// A grid configuration from the wire, unset fields at their defaults,
/// validated.
///
/// # Errors
/// [`WireError`] naming what makes no sense.
pub fn grid_from_wire(g: Option<&v1::GridConfig>) -> Result<GridConfig, WireError> {
    let d = GridConfig::default();
    let Some(g) = g else { return Ok(d) };
    fn narrow<T: TryFrom<u32>>(
        v: Option<u32>,
        default: T,
        field: &'static str,
    ) -> Result<T, WireError> {
        v.map_or(Ok(default), |value| {
            T::try_from(value).map_err(|_| WireError::TooLarge { field, value })
        })
    }
    let config = GridConfig {
        n_c: narrow(g.n_c, d.n_c, "n_c")?,
        n_r: narrow(g.n_r, d.n_r, "n_r")?,
        p_max: narrow(g.p_max, d.p_max, "p_max")?,
        wrap: g.wrap.unwrap_or(d.wrap),
        max_steps: g.max_steps.unwrap_or(d.max_steps),
    };
    config.validate()?;
    Ok(config)
}

/// The wire enum of an action.
pub fn action_to_wire(a: Action) -> v1::Action {
    tandem_proto::action_from_index(a.index() as i64)
        .unwrap_or_else(|_| unreachable!("every action has a wire value"))
}

/// The wire enum of a grid step's event.
pub fn event_to_wire(e: Event) -> v1::Event {
    match e {
        Event::Move => v1::Event::Move,
        Event::Cut => v1::Event::Cut,
        Event::Store => v1::Event::Store,
        Event::Goal => v1::Event::Goal,
        Event::OutOfBounds => v1::Event::OutOfBounds,
        Event::Collision => v1::Event::Collision,
        Event::Trapped => v1::Event::Trapped,
    }
}

/// The wire enum of a human action (UNSPECIFIED for none).
pub fn human_to_wire(a: HumanAction) -> v1::Action {
    a.map_or(v1::Action::Unspecified, action_to_wire)
}

/// The human action of a wire value (`Some(None)`: no action); `None` for a
/// value outside the enum.
pub fn human_from_wire(value: i32) -> Option<HumanAction> {
    let action = v1::Action::try_from(value).ok()?;
    tandem_env::human_action_from_index(i64::from(tandem_proto::action_index(action))).ok()
}

/// The wire enum of a simulated human preset.
pub fn preset_to_wire(p: Preset) -> v1::HumanPreset {
    match p {
        Preset::Expert => v1::HumanPreset::Expert,
        Preset::LeastNoisy => v1::HumanPreset::LeastNoisy,
        Preset::Medium => v1::HumanPreset::Medium,
        Preset::Random => v1::HumanPreset::Random,
    }
}

/// The preset of a wire value; `None` for UNSPECIFIED or a value outside
/// the enum.
pub fn preset_from_wire(value: i32) -> Option<Preset> {
    match v1::HumanPreset::try_from(value).ok()? {
        v1::HumanPreset::Expert => Some(Preset::Expert),
        v1::HumanPreset::LeastNoisy => Some(Preset::LeastNoisy),
        v1::HumanPreset::Medium => Some(Preset::Medium),
        v1::HumanPreset::Random => Some(Preset::Random),
        v1::HumanPreset::Unspecified => None,
    }
}

/// The wire enum of an R1 scale; `None` asks for the platform default.
pub fn r1_scale_to_wire(scale: Option<R1Scale>) -> v1::R1Scale {
    match scale {
        None => v1::R1Scale::Unspecified,
        Some(R1Scale::Literal) => v1::R1Scale::Literal,
        Some(R1Scale::Normalised) => v1::R1Scale::Normalised,
    }
}

/// The R1 scale of a wire value: `Ok(None)` for UNSPECIFIED, `Err` with the
/// value for one outside the enum.
pub fn r1_scale_from_wire(value: i32) -> Result<Option<R1Scale>, i32> {
    match v1::R1Scale::try_from(value).map_err(|_| value)? {
        v1::R1Scale::Unspecified => Ok(None),
        v1::R1Scale::Literal => Ok(Some(R1Scale::Literal)),
        v1::R1Scale::Normalised => Ok(Some(R1Scale::Normalised)),
    }
}

/// The wire enum of an agent's rule.
pub fn rule_to_wire(rule: GuardRule) -> v1::AgentRule {
    match rule {
        GuardRule::Guarded => v1::AgentRule::Guarded,
        GuardRule::Blocked => v1::AgentRule::Blocked,
        GuardRule::Greedy => v1::AgentRule::Greedy,
    }
}

/// The rule of a wire value (UNSPECIFIED is the default,
/// [`GuardRule::Guarded`]); `Err` with the value for one outside the enum.
pub fn rule_from_wire(value: i32) -> Result<GuardRule, i32> {
    match v1::AgentRule::try_from(value).map_err(|_| value)? {
        v1::AgentRule::Unspecified | v1::AgentRule::Guarded => Ok(GuardRule::Guarded),
        v1::AgentRule::Blocked => Ok(GuardRule::Blocked),
        v1::AgentRule::Greedy => Ok(GuardRule::Greedy),
    }
}

/// JSON of a `google.protobuf.Struct` (how jobs receive their settings).
pub fn struct_to_json(s: &prost_types::Struct) -> serde_json::Value {
    serde_json::Value::Object(
        s.fields
            .iter()
            .map(|(k, v)| (k.clone(), value_to_json(v)))
            .collect(),
    )
}

fn value_to_json(v: &prost_types::Value) -> serde_json::Value {
    use prost_types::value::Kind;
    match &v.kind {
        None | Some(Kind::NullValue(_)) => serde_json::Value::Null,
        Some(Kind::BoolValue(b)) => serde_json::Value::Bool(*b),
        Some(Kind::StringValue(s)) => serde_json::Value::String(s.clone()),
        Some(Kind::StructValue(s)) => struct_to_json(s),
        Some(Kind::ListValue(l)) => {
            serde_json::Value::Array(l.values.iter().map(value_to_json).collect())
        }
        // Struct numbers are doubles; whole ones become integers so that
        // integer settings (steps, seed) parse.
        Some(Kind::NumberValue(n)) if n.fract() == 0.0 && n.abs() < 9.0e15 => {
            serde_json::Value::from(*n as i64)
        }
        Some(Kind::NumberValue(n)) => serde_json::Value::from(*n),
    }
}

/// A `google.protobuf.Struct` of a JSON object; `None` for any other JSON.
pub fn json_to_struct(value: serde_json::Value) -> Option<prost_types::Struct> {
    fn convert(v: serde_json::Value) -> prost_types::Value {
        use prost_types::value::Kind;
        let kind = match v {
            serde_json::Value::Null => Kind::NullValue(0),
            serde_json::Value::Bool(b) => Kind::BoolValue(b),
            serde_json::Value::Number(n) => Kind::NumberValue(n.as_f64().unwrap_or(0.0)),
            serde_json::Value::String(s) => Kind::StringValue(s),
            serde_json::Value::Array(a) => Kind::ListValue(prost_types::ListValue {
                values: a.into_iter().map(convert).collect(),
            }),
            serde_json::Value::Object(o) => Kind::StructValue(prost_types::Struct {
                fields: o.into_iter().map(|(k, v)| (k, convert(v))).collect(),
            }),
        };
        prost_types::Value { kind: Some(kind) }
    }
    match value {
        serde_json::Value::Object(o) => Some(prost_types::Struct {
            fields: o.into_iter().map(|(k, v)| (k, convert(v))).collect(),
        }),
        _ => None,
    }
}

/// A wire duration of `ms` milliseconds (prost-types' conversion of
/// [`std::time::Duration`]).
pub fn duration_from_millis(ms: u64) -> prost_types::Duration {
    prost_types::Duration::try_from(std::time::Duration::from_millis(ms)).unwrap_or(
        prost_types::Duration {
            seconds: i64::MAX,
            nanos: 0,
        },
    )
}

/// A wire duration in whole milliseconds; 0 for a negative one.
pub fn millis_of_duration(d: &prost_types::Duration) -> u64 {
    std::time::Duration::try_from(*d)
        .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

/// A wire timestamp of `us` microseconds since the Unix epoch (the
/// datastore's unit), before the epoch included.
pub fn timestamp_from_micros(us: i64) -> prost_types::Timestamp {
    prost_types::Timestamp {
        seconds: us.div_euclid(1_000_000),
        nanos: (us.rem_euclid(1_000_000) * 1000) as i32,
    }
}

/// A wire timestamp in microseconds since the Unix epoch.
pub fn micros_of_timestamp(t: &prost_types::Timestamp) -> i64 {
    t.seconds
        .saturating_mul(1_000_000)
        .saturating_add(i64::from(t.nanos) / 1000)
}

/// The wire form of an observation.
pub fn observation_to_wire(o: &Observation) -> v1::Observation {
    v1::Observation {
        sector: u32::from(o.pos[0]),
        ring: u32::from(o.pos[1]),
        payload: u32::from(o.payload),
        s3: o.s3.iter().map(|&v| i32::from(v)).collect(),
    }
}

/// The wire form of a step's options.
pub fn options_to_wire(o: &OptionStep) -> v1::StepOptions {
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
pub fn metrics_to_wire(m: &EpisodeMetrics) -> v1::EpisodeMetrics {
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

/// A wire timestamp in milliseconds since the Unix epoch.
pub fn millis_of_timestamp(t: &prost_types::Timestamp) -> i64 {
    t.seconds.saturating_mul(1000) + i64::from(t.nanos) / 1_000_000
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn microsecond_timestamps_round_trip_including_before_the_epoch() {
        for us in [0, 1, 999_999, 1_765_000_000_123_456, -1, -1_500_000] {
            let t = timestamp_from_micros(us);
            assert!((0..1_000_000_000).contains(&t.nanos));
            assert_eq!(micros_of_timestamp(&t), us);
        }
    }

    #[test]
    fn every_event_keeps_its_name_on_the_wire() {
        let events = [
            Event::Move,
            Event::Cut,
            Event::Store,
            Event::Goal,
            Event::OutOfBounds,
            Event::Collision,
            Event::Trapped,
        ];
        let wire: std::collections::HashSet<_> = events.iter().map(|&e| event_to_wire(e)).collect();
        assert_eq!(wire.len(), events.len(), "two events share a wire value");
        for e in events {
            assert_eq!(tandem_proto::names::name(event_to_wire(e)), e.name());
        }
    }

    #[test]
    fn wire_actions_outside_the_enum_are_not_actions() {
        assert_eq!(human_from_wire(0), Some(None));
        assert_eq!(human_from_wire(1), Some(Some(Action::Left)));
        assert_eq!(human_from_wire(4), Some(Some(Action::Back)));
        assert_eq!(human_from_wire(5), None);
        assert_eq!(human_from_wire(-1), None);
        for a in Action::ALL {
            assert_eq!(
                human_from_wire(human_to_wire(Some(a)) as i32),
                Some(Some(a))
            );
        }
    }

    #[test]
    fn unset_grid_fields_take_defaults_and_bad_ones_are_refused() {
        assert_eq!(grid_from_wire(None).unwrap(), GridConfig::default());
        let g = grid_from_wire(Some(&v1::GridConfig {
            n_c: Some(6),
            ..v1::GridConfig::default()
        }))
        .unwrap();
        assert_eq!((g.n_c, g.n_r), (6, 3));
        let err = grid_from_wire(Some(&v1::GridConfig {
            n_c: Some(1),
            ..v1::GridConfig::default()
        }))
        .unwrap_err();
        assert!(matches!(err, WireError::Grid(_)), "{err}");
        let err = grid_from_wire(Some(&v1::GridConfig {
            p_max: Some(300),
            ..v1::GridConfig::default()
        }))
        .unwrap_err();
        assert_eq!(
            err,
            WireError::TooLarge {
                field: "p_max",
                value: 300
            }
        );
    }

    #[test]
    fn r1_scales_round_trip_and_unknown_values_are_refused() {
        for scale in [None, Some(R1Scale::Literal), Some(R1Scale::Normalised)] {
            assert_eq!(
                r1_scale_from_wire(r1_scale_to_wire(scale) as i32),
                Ok(scale)
            );
        }
        assert_eq!(r1_scale_from_wire(9), Err(9));
    }

    #[test]
    fn job_settings_survive_the_struct_round_trip() {
        let settings = serde_json::json!({
            "steps": 200000, "seed": 1, "lr": 0.5, "name": "x",
            "humans": ["random", "medium"], "ppo": {"n_envs": 8}, "none": null, "on": true
        });
        let s = json_to_struct(settings.clone()).unwrap();
        assert_eq!(
            struct_to_json(&s),
            settings,
            "whole numbers come back as integers"
        );
        assert!(json_to_struct(serde_json::json!([1, 2])).is_none());
    }

    #[test]
    fn presets_round_trip_and_unknown_values_are_none() {
        for p in Preset::ALL {
            assert_eq!(preset_from_wire(preset_to_wire(p) as i32), Some(p));
        }
        assert_eq!(preset_from_wire(0), None);
        assert_eq!(preset_from_wire(9), None);
    }

    #[test]
    fn milliseconds_go_to_the_wire_and_back() {
        for ms in [0, 1, 999, 1000, 2300, 3_600_000] {
            assert_eq!(millis_of_duration(&duration_from_millis(ms)), ms);
        }
        let d = duration_from_millis(2300);
        assert_eq!((d.seconds, d.nanos), (2, 300_000_000));
        let negative = prost_types::Duration {
            seconds: -1,
            nanos: 0,
        };
        assert_eq!(millis_of_duration(&negative), 0);
        let t = prost_types::Timestamp {
            seconds: 1_700_000_000,
            nanos: 250_000_000,
        };
        assert_eq!(millis_of_timestamp(&t), 1_700_000_000_250);
    }
}
