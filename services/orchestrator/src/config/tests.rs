//! The trial specification's unit tests.

use super::*;
use tandem_env::R1Scale;
use tonic::Code;

fn shared() -> v1::TrialSpec {
    v1::TrialSpec {
        human: Some(v1::HumanSpec {
            kind: Some(v1::human_spec::Kind::Preset(v1::HumanPreset::Medium as i32)),
        }),
        agent: Some(v1::AgentSpec {
            kind: Some(v1::agent_spec::Kind::ModelVersion(String::new())),
            ..Default::default()
        }),
        assist: Some(v1::AssistSettings {
            c1: 10.0,
            c2: 5.0,
            override_enabled: true,
            override_probability: 0.0,
            r1_scale: v1::R1Scale::Normalised as i32,
        }),
        ..v1::TrialSpec::default()
    }
}

fn with_assist(assist: v1::AssistSettings) -> v1::TrialSpec {
    v1::TrialSpec {
        assist: Some(assist),
        ..shared()
    }
}

#[test]
fn a_shared_spec_round_trips_with_defaults_filled_in() {
    let c = TrialConfig::from_proto(&shared(), 42).unwrap();
    assert_eq!(c.kind(), v1::TrialKind::Shared);
    assert_eq!(c.seed, 42);
    assert_eq!(
        c.agent,
        AgentConfig::Model {
            version: "latest".into(),
            rule: GuardRule::Guarded,
        }
    );
    assert_eq!(c.assist.override_p, Some(DEFAULT_OVERRIDE_P));
    assert_eq!(c.assist.r1_scale, R1Scale::Normalised);
    assert_eq!(c.machine, MachineConfig::default());
    let again = TrialConfig::from_proto(&c.to_proto(), 7).unwrap();
    assert_eq!(again, c, "the seed used is kept");
    // A machine of its own and a time scale travel with the spec.
    let mut machine = MachineConfig::default();
    machine.crane.boom = 5.2;
    machine.operations.deposit = 6.5;
    let spec = v1::TrialSpec {
        machine: json_to_struct(serde_json::to_value(machine).unwrap()),
        time_scale: 0.25,
        fallback: v1::Fallback::Planner as i32,
        ..shared()
    };
    let c = TrialConfig::from_proto(&spec, 1).unwrap();
    assert_eq!((c.machine, c.time_scale), (machine, 0.25));
    assert_eq!(c.fallback, Fallback::Planner);
    assert_eq!(TrialConfig::from_proto(&c.to_proto(), 2).unwrap(), c);
    let json = serde_json::to_string(&c).unwrap();
    assert_eq!(serde_json::from_str::<TrialConfig>(&json).unwrap(), c);
}

#[test]
fn nonsense_specs_are_invalid_arguments_naming_the_field() {
    let cases: Vec<(v1::TrialSpec, &str)> = vec![
        (v1::TrialSpec::default(), "a human, an agent"),
        (
            v1::TrialSpec {
                layout: Some(v1::Layout { trees: vec![1, 2] }),
                ..shared()
            },
            "layout",
        ),
        (
            v1::TrialSpec {
                human: Some(v1::HumanSpec {
                    kind: Some(v1::human_spec::Kind::Preset(9)),
                }),
                ..shared()
            },
            "preset",
        ),
        (
            with_assist(v1::AssistSettings {
                override_enabled: true,
                override_probability: 1.5,
                ..v1::AssistSettings::default()
            }),
            "override",
        ),
        (
            v1::TrialSpec {
                machine: json_to_struct(serde_json::json!({"crane": {"stik": 1.0}})),
                ..shared()
            },
            "machine: unknown field",
        ),
        (
            v1::TrialSpec {
                machine: json_to_struct(
                    serde_json::json!({"region": {"inner_radius": 6.0, "ring_width": 2.0}}),
                ),
                ..shared()
            },
            "ring 1's key points",
        ),
        (
            v1::TrialSpec {
                time_scale: -1.0,
                ..shared()
            },
            "time_scale",
        ),
        (
            v1::TrialSpec {
                fallback: 9,
                ..shared()
            },
            "fallback 9",
        ),
        (
            with_assist(v1::AssistSettings {
                r1_scale: 7,
                ..v1::AssistSettings::default()
            }),
            "r1_scale",
        ),
        (
            v1::TrialSpec {
                human_timeout: Some(prost_types::Duration {
                    seconds: -1,
                    nanos: 0,
                }),
                ..shared()
            },
            "human_timeout",
        ),
    ];
    for (spec, needle) in cases {
        let err = tonic::Status::from(TrialConfig::from_proto(&spec, 0).unwrap_err());
        assert_eq!(err.code(), Code::InvalidArgument);
        assert!(err.message().contains(needle), "{needle}: {err}");
    }
}

/// The datastore lists a recorded trial's conditions from its stored
/// `spec_json` by field name (`tandem_datastore::recorded_trial`): a
/// renamed or restructured field here would silently empty them there.
#[test]
fn the_datastore_reads_the_conditions_of_a_stored_config() {
    let spec = v1::TrialSpec {
        human_timeout: Some(prost_types::Duration {
            seconds: 2,
            nanos: 400_000_000,
        }),
        labels: [("tick_ms".to_owned(), "400".to_owned())].into(),
        time_scale: 0.5,
        ..with_assist(v1::AssistSettings {
            c1: 3.0,
            c2: 7.0,
            override_enabled: true,
            override_probability: 0.25,
            r1_scale: v1::R1Scale::Unspecified as i32,
        })
    };
    let config = TrialConfig::from_proto(&spec, 99).unwrap();
    let row = tandem_datastore::TrialRow {
        id: "t".into(),
        kind: v1::TrialKind::Shared,
        human: "medium".into(),
        agent_version: "shared:1".into(),
        spec_json: serde_json::to_string(&config).unwrap(),
        layout: vec![0; 24],
        started_us: 1,
        ended_us: None,
        outcome: None,
        metrics: None,
        error: None,
    };
    let listed = tandem_datastore::recorded_trial(&row);
    assert_eq!(
        listed.conditions,
        Some(v1::TrialConditions {
            seed: 99,
            c1: 3.0,
            c2: 7.0,
            override_probability: 0.25,
            human_timeout_ms: 2400,
            tick_ms: 400,
            time_scale: 0.5,
        })
    );
    assert_eq!(listed.labels["tick_ms"], "400");
}
