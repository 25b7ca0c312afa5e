//! Hostile input (issue 13, "fuzzing"): layout and configuration JSON of
//! any shape is refused with an error, never a panic, and what is accepted
//! is valid. Bounded (proptest's case count), so it runs in every test run.

use proptest::prelude::*;
use serde_json::Value;
use tandem_env::{GridConfig, GridWorld, Layout};

/// JSON values of any shape, with numbers at the edges.
fn json() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<i64>().prop_map(Value::from),
        prop::sample::select(vec![0.0, -1.0, 0.5, 1e300, -1e300, 65536.0, 4e9])
            .prop_map(Value::from),
        "[a-z_]{0,8}".prop_map(Value::String),
    ];
    leaf.prop_recursive(4, 48, 8, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..10).prop_map(Value::Array),
            prop::collection::btree_map(
                prop::sample::select(vec![
                    "n_c",
                    "n_r",
                    "p_max",
                    "wrap",
                    "max_steps",
                    "trees",
                    "x"
                ])
                .prop_map(str::to_owned),
                inner,
                0..6
            )
            .prop_map(|m| Value::Object(m.into_iter().collect())),
        ]
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn any_config_json_is_refused_or_valid(value in json(), text in "\\PC{0,64}") {
        for input in [value.to_string(), text] {
            if let Ok(config) = GridConfig::from_json(&input) {
                prop_assert!(config.validate().is_ok());
            }
        }
    }

    #[test]
    fn any_layout_json_is_refused_or_playable(
        trees in prop::collection::vec(prop::collection::vec(json(), 0..5), 0..10),
        text in "\\PC{0,64}",
    ) {
        let config = GridConfig::default();
        let value = serde_json::json!({ "trees": trees });
        for input in [value.to_string(), text] {
            if let Ok(layout) = Layout::from_json(&config, &input) {
                prop_assert_eq!(layout.trees().len(), config.cells());
                // A valid layout makes a world that can be stepped.
                let mut world = GridWorld::new(config, &layout);
                let _ = world.step(tandem_env::Action::Front);
            }
        }
    }
}
