//! Hostile WebSocket messages (issue 13, "fuzzing"): any text a page could
//! send is parsed into a message or refused with a protocol error, never a
//! panic. Bounded by proptest's case count.

use proptest::prelude::*;
use tandem_gateway::protocol::{MAX_MESSAGE, parse};

/// Messages that look like the protocol's, with values at the edges.
fn message_like() -> impl Strategy<Value = String> {
    let value = prop_oneof![
        Just("null".to_owned()),
        Just("1e999".to_owned()),
        Just("-1".to_owned()),
        Just("18446744073709551616".to_owned()),
        any::<i64>().prop_map(|n| n.to_string()),
        "\"[a-z0-9-]{0,12}\"".prop_map(|s| s),
        Just("[]".to_owned()),
        Just("{}".to_owned()),
    ];
    let key = prop::sample::select(vec![
        "v", "type", "trial", "token", "step", "action", "held", "c1", "c2", "override", "x",
    ]);
    prop::collection::vec((key, value), 0..8).prop_map(|fields| {
        let body: Vec<String> = fields
            .iter()
            .map(|(k, v)| format!("\"{k}\": {v}"))
            .collect();
        format!("{{{}}}", body.join(", "))
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1024, ..ProptestConfig::default() })]

    #[test]
    fn any_message_is_parsed_or_refused(like in message_like(), text in "\\PC{0,128}") {
        for input in [like, text] {
            if let Err(e) = parse(&input) {
                prop_assert!(!e.message.is_empty());
                prop_assert!(e.message.len() <= MAX_MESSAGE + 512, "{}", e.message.len());
            }
        }
    }
}
