//! Hostile trial specifications and corrupt datastore records (issue 13,
//! "fuzzing"): a spec of any content is validated into a trial or refused
//! with INVALID_ARGUMENT, never a panic, and what is accepted round-trips;
//! a step row whose JSON columns are damaged reads back as a `Corrupt`
//! error. Bounded by proptest's case count.

use proptest::prelude::*;
use prost::Message;
use tandem_datastore::{Datastore, DatastoreError};
use tandem_orchestrator::TrialConfig;
use tandem_proto::v1;

fn edge_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>(),
        prop::sample::select(vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::NAN,
            f64::INFINITY,
            f64::MIN,
            1e308
        ]),
    ]
}

fn spec() -> impl Strategy<Value = v1::TrialSpec> {
    let grid = (
        prop::option::of(0u32..70_000),
        prop::option::of(0u32..70_000),
        prop::option::of(0u32..300),
        prop::option::of(any::<bool>()),
        prop::option::of(any::<u32>()),
    )
        .prop_map(|(n_c, n_r, p_max, wrap, max_steps)| v1::GridConfig {
            n_c,
            n_r,
            p_max,
            wrap,
            max_steps,
        });
    let layout = prop::option::of(prop::collection::vec(0u32..300, 0..40))
        .prop_map(|t| t.map(|trees| v1::Layout { trees }));
    let human = prop::option::of(prop_oneof![
        "[a-z]{0,8}".prop_map(|name| v1::human_spec::Kind::Client(v1::ClientHuman { name })),
        (-3i32..8).prop_map(v1::human_spec::Kind::Preset),
        prop::collection::vec("[a-z0-9-]{0,40}", 0..4)
            .prop_map(|trial_ids| v1::human_spec::Kind::Replay(v1::ReplayHuman { trial_ids })),
    ])
    .prop_map(|kind| kind.map(|k| v1::HumanSpec { kind: Some(k) }));
    let agent = prop::option::of(prop_oneof![
        any::<bool>().prop_map(v1::agent_spec::Kind::Planner),
        "[a-z:0-9]{0,12}".prop_map(v1::agent_spec::Kind::ModelVersion),
    ])
    .prop_map(|kind| {
        kind.map(|k| v1::AgentSpec {
            kind: Some(k),
            ..Default::default()
        })
    });
    let assist = prop::option::of((edge_f64(), edge_f64(), any::<bool>(), edge_f64(), -2i32..5))
        .prop_map(|a| {
            a.map(
                |(c1, c2, override_enabled, override_probability, r1_scale)| v1::AssistSettings {
                    c1,
                    c2,
                    override_enabled,
                    override_probability,
                    r1_scale,
                },
            )
        });
    let timeout = prop::option::of((any::<i64>(), any::<i32>()))
        .prop_map(|t| t.map(|(seconds, nanos)| prost_types::Duration { seconds, nanos }));
    (grid, layout, human, agent, assist, timeout, edge_f64()).prop_map(
        |(grid, layout, human, agent, assist, human_timeout, time_scale)| v1::TrialSpec {
            grid: Some(grid),
            layout,
            human,
            agent,
            assist,
            human_timeout,
            time_scale,
            ..v1::TrialSpec::default()
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1024, ..ProptestConfig::default() })]

    #[test]
    fn any_spec_is_accepted_and_round_trips_or_is_refused(spec in spec()) {
        match TrialConfig::from_proto(&spec, 7) {
            Ok(config) => {
                let again = TrialConfig::from_proto(&config.to_proto(), 7);
                prop_assert_eq!(again.ok(), Some(config));
            }
            Err(e) => prop_assert_eq!(tonic::Status::from(e).code(), tonic::Code::InvalidArgument),
        }
    }

    #[test]
    fn any_bytes_decoded_as_a_spec_are_validated_without_panic(
        bytes in prop::collection::vec(any::<u8>(), 0..256),
    ) {
        if let Ok(spec) = v1::TrialSpec::decode(bytes.as_slice()) {
            let _ = TrialConfig::from_proto(&spec, 7);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn a_damaged_step_row_reads_back_as_corrupt(
        column in prop::sample::select(vec!["state_json", "trees_json", "z1_json", "after_json", "options_json"]),
        text in "\\PC{0,40}",
    ) {
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        runtime.block_on(async {
            let dir = tempfile::tempdir().unwrap();
            let url = format!("sqlite://{}", dir.path().join("f.db").display());
            let store = Datastore::connect(&url).await.unwrap();
            sqlx::any::install_default_drivers();
            let raw = sqlx::AnyPool::connect(&url).await.unwrap();
            sqlx::query("INSERT INTO trials (id, kind, human, agent_version, spec_json, layout_json, started_us) VALUES ('t', 'manual', 'a', '', '{}', '[0]', 1)")
                .execute(&raw).await.unwrap();
            // A well-formed row but for `column`, which holds `text`.
            let mut values = vec![
                ("state_json", r#"'{"pos":[0,0],"payload":0,"s3":[]}'"#),
                ("trees_json", "'[0]'"),
                ("z1_json", "'[]'"),
                ("after_json", "NULL"),
                ("options_json", "NULL"),
            ];
            for (name, value) in &mut values {
                if *name == column {
                    *value = "$1";
                }
            }
            let (names, given): (Vec<&str>, Vec<&str>) = values.into_iter().unzip();
            sqlx::query(sqlx::AssertSqlSafe(format!(
                "INSERT INTO steps (trial_id, step, human_action, executed_action, overridden, r1, r2, reward, event, terminated, truncated, time_us, {}) \
                 VALUES ('t', 0, -1, 0, 0, 0, 0, 0, 'move', 0, 0, 1, {})",
                names.join(", "),
                given.join(", ")
            )))
            .bind(&text)
            .execute(&raw)
            .await
            .unwrap();
            raw.close().await;
            match store.steps("t", 0).await {
                Ok(steps) => assert_eq!(steps.len(), 1),
                Err(e) => assert!(matches!(e, DatastoreError::Corrupt(_)), "{e}"),
            }
            store.close().await;
        });
    }
}
