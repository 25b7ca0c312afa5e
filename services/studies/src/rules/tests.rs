use std::collections::HashSet;

use tandem_proto::v1;
use tandem_wire::study::{Part, StudyJson};

use super::*;

fn study(counterbalance: bool) -> v1::StudyDefinition {
    let json: StudyJson = serde_json::from_value(serde_json::json!({
        "name": "trust-1",
        "counterbalance": counterbalance,
        "practice": {"name": "try", "mode": "shared", "episodes": 1},
        "blocks": [
            {"name": "alone", "mode": "manual", "episodes": 2, "seeds": [11, 12]},
            {"name": "with", "mode": "shared", "episodes": 1, "tick_ms": 400},
            {"name": "see", "mode": "watch", "episodes": 1}
        ],
        "questionnaire": [{"id": "trust", "text": "Trust?"}]
    }))
    .unwrap();
    v1::StudyDefinition::from(&json)
}

/// A 1..`max` item.
fn item(id: &str, text: &str, max: u32) -> v1::QuestionnaireItem {
    v1::QuestionnaireItem {
        id: id.into(),
        text: text.into(),
        min: 1,
        max,
        ..v1::QuestionnaireItem::default()
    }
}

/// Asserts `def` is refused with a message naming `field` first.
fn refused_naming(def: &v1::StudyDefinition, field: &str) {
    let e = tonic::Status::from(validate(def).unwrap_err());
    assert_eq!(e.code(), tonic::Code::InvalidArgument, "{field}");
    assert!(e.message().starts_with(field), "{field}: {}", e.message());
}

/// A field's name and a change that spoils it.
type Spoil = (&'static str, fn(&mut v1::StudyDefinition));

#[test]
fn a_valid_study_passes_and_each_bad_field_is_named() {
    validate(&study(false)).unwrap();
    let cases: [Spoil; 13] = [
        ("name", |d| d.name = "two words".into()),
        ("questionnaire[0]", |d| {
            d.questionnaire[0].kind = v1::ItemKind::Choice as i32;
            d.questionnaire[0].options = vec!["only".into()];
        }),
        ("questionnaire[0]", |d| {
            d.questionnaire[0].kind = v1::ItemKind::Choice as i32;
            d.questionnaire[0].options = vec!["a".into(), "b".into()];
            d.questionnaire[0].expect = "c".into();
        }),
        ("questionnaire[0]", |d| {
            d.questionnaire[0].expect = "99".into()
        }),
        ("participant_panels", |d| {
            d.participant_panels = vec!["z1".into(), "debugger".into()]
        }),
        ("blocks", |d| d.blocks.clear()),
        ("blocks[0]", |d| d.blocks[0].episodes = 0),
        ("blocks[1]", |d| d.blocks[1].tick_ms = 50),
        ("blocks[2]", |d| d.blocks[2].tick_ms = 400),
        ("blocks[1]", |d| d.blocks[1].agent = "none".into()),
        ("blocks[0]", |d| {
            d.blocks[0].human_timeout = Some(prost_types::Duration {
                seconds: -1,
                nanos: 0,
            })
        }),
        ("questionnaire[0]", |d| d.questionnaire[0].max = 1),
        ("redirect_url", |d| {
            d.redirect_url = "javascript:alert(1)".into()
        }),
    ];
    for (field, spoil) in cases {
        let mut d = study(false);
        spoil(&mut d);
        refused_naming(&d, field);
    }
    let mut d = study(false);
    d.participant_panels = vec!["step".into(), "events".into()];
    validate(&d).unwrap();
    // Every kind of item, an attention check among them.
    d.questionnaire[0].kind = v1::ItemKind::Choices as i32;
    d.questionnaire[0].options = vec!["keys".into(), "pad".into()];
    d.questionnaire.push(v1::QuestionnaireItem {
        id: "why".into(),
        text: "Why?".into(),
        kind: v1::ItemKind::Text as i32,
        ..v1::QuestionnaireItem::default()
    });
    d.questionnaire.push(v1::QuestionnaireItem {
        id: "check".into(),
        text: "Pick b".into(),
        kind: v1::ItemKind::Choice as i32,
        options: vec!["a".into(), "b".into()],
        expect: "b".into(),
        ..v1::QuestionnaireItem::default()
    });
    validate(&d).unwrap();
    d.blocks[0].layouts = vec![v1::Layout { trees: vec![1, 2] }];
    assert!(validate(&d).unwrap_err().to_string().contains("layouts[0]"));
}

#[test]
fn counterbalanced_orders_are_a_latin_square() {
    let d = study(true);
    let orders: Vec<Vec<u32>> = (0..3).map(|i| order_for(&d, i)).collect();
    assert_eq!(orders[0], vec![0, 1, 2]);
    for place in 0..3 {
        let at: HashSet<u32> = orders.iter().map(|o| o[place]).collect();
        assert_eq!(at.len(), 3, "each block once at place {place}: {orders:?}");
    }
    assert_eq!(order_for(&study(false), 2), vec![0, 1, 2]);
}

/// How often each block stands at each place, and how often each block
/// comes right after each other, over participants `from..from + count`.
fn tally(def: &v1::StudyDefinition, from: u32, count: u32) -> (Vec<Vec<u32>>, Vec<Vec<u32>>) {
    let n = def.blocks.len();
    let mut at = vec![vec![0; n]; n];
    let mut after = vec![vec![0; n]; n];
    for i in from..from + count {
        let order = order_for(def, i);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..n as u32).collect::<Vec<_>>(), "{order:?}");
        for (place, &b) in order.iter().enumerate() {
            at[place][b as usize] += 1;
        }
        for pair in order.windows(2) {
            after[pair[0] as usize][pair[1] as usize] += 1;
        }
    }
    (at, after)
}

#[test]
fn balanced_orders_put_each_block_after_each_other_equally_often() {
    for n in 1..=7_u32 {
        let mut def = v1::StudyDefinition {
            blocks: vec![v1::StudyBlock::default(); n as usize],
            counterbalance: true,
            balanced: true,
            ..v1::StudyDefinition::default()
        };
        let rows = if n % 2 == 0 { n } else { 2 * n };
        // Any run of `rows` consecutive participants, not only the first.
        for from in [0, 5] {
            let (at, after) = tally(&def, from, rows);
            let times = rows / n;
            for (place, counts) in at.iter().enumerate() {
                assert!(
                    counts.iter().all(|&c| c == times),
                    "n {n}: place {place} {counts:?}"
                );
            }
            for (a, counts) in after.iter().enumerate() {
                for (b, &c) in counts.iter().enumerate() {
                    let want = if a == b { 0 } else { times };
                    assert_eq!(c, want, "n {n}: {b} right after {a}");
                }
            }
        }
        // A rotation is a Latin square but not balanced: with three blocks
        // the first never comes right after the second.
        def.balanced = false;
        if n == 3 {
            let (_, after) = tally(&def, 0, 6);
            assert_eq!(after[1][0], 0);
        }
    }
    let mut d = study(false);
    d.balanced = true;
    refused_naming(&d, "balanced");
}

#[test]
fn a_block_with_its_own_questionnaire_asks_it_and_others_ask_the_studys() {
    let mut d = study(false);
    // The study asks nothing; block 1 asks its own item.
    d.questionnaire.clear();
    d.blocks[1].questionnaire = vec![item("agent", "Did the agent help?", 5)];
    validate(&d).unwrap();
    let order = order_for(&d, 0);
    let t = |id: &str, b: Part, e: u32| (id.to_owned(), b, e, Played::Done);
    let mut played = vec![
        t("p", Part::Practice, 0),
        t("a", Part::Block(0), 0),
        t("b", Part::Block(0), 1),
    ];
    let none = HashSet::new();
    let after_first = progress(&d, &order, true, &played, &none);
    assert_eq!(
        (after_first.stage, after_first.block),
        (v1::ParticipantStage::Block, Some(Part::Block(1))),
        "block 0 asks nothing: the study asks nothing"
    );
    played.push(t("c", Part::Block(1), 0));
    let asked = progress(&d, &order, true, &played, &none);
    assert_eq!(
        (asked.stage, asked.block),
        (v1::ParticipantStage::Questionnaire, Some(Part::Block(1)))
    );
    let answered: HashSet<Part> = [Part::Block(1)].into();
    assert_eq!(
        progress(&d, &order, true, &played, &answered).block,
        Some(Part::Block(2))
    );

    let mut bad = d.clone();
    bad.blocks[1].questionnaire[0].max = 1;
    refused_naming(&bad, "blocks[1].questionnaire[0]");
    let mut practice = d.clone();
    practice.practice.as_mut().unwrap().questionnaire = d.blocks[1].questionnaire.clone();
    refused_naming(&practice, "practice.questionnaire");
}

#[test]
fn the_final_questionnaire_comes_after_the_last_block_and_its_questionnaire() {
    let mut d = study(false);
    d.final_questionnaire = vec![item("prefer", "Which part did you prefer?", 3)];
    validate(&d).unwrap();
    let order = order_for(&d, 0);
    let t = |id: &str, b: Part, e: u32| (id.to_owned(), b, e, Played::Done);
    let played = [
        t("p", Part::Practice, 0),
        t("a", Part::Block(0), 0),
        t("b", Part::Block(0), 1),
        t("c", Part::Block(1), 0),
        t("d", Part::Block(2), 0),
    ];
    let blocks: HashSet<Part> = [Part::Block(0), Part::Block(1)].into();
    let last = progress(&d, &order, true, &played, &blocks);
    assert_eq!(
        (last.stage, last.block),
        (v1::ParticipantStage::Questionnaire, Some(Part::Block(2))),
        "the last block's questionnaire first"
    );
    let mut answered: HashSet<Part> = [Part::Block(0), Part::Block(1), Part::Block(2)].into();
    let last = progress(&d, &order, true, &played, &answered);
    assert_eq!(
        (last.stage, last.block),
        (v1::ParticipantStage::Questionnaire, Some(Part::Final))
    );
    answered.insert(Part::Final);
    let done = progress(&d, &order, true, &played, &answered);
    assert_eq!(done.stage, v1::ParticipantStage::Finished);
    d.final_questionnaire[0].text.clear();
    refused_naming(&d, "final_questionnaire[0]");
}

#[test]
fn an_episode_trial_is_the_participants_and_labelled() {
    let d = study(false);
    let manual = spec_of(&d.blocks[0], "p-7", "trust-1", Part::Block(0), 1);
    assert_eq!(manual.seed, Some(12), "episode 1 takes the second seed");
    assert!(manual.agent.is_none() && manual.record && manual.record_suggestion);
    let Some(v1::human_spec::Kind::Client(c)) = manual.human.and_then(|h| h.kind) else {
        panic!("a client human")
    };
    assert_eq!(c.name, "p-7");
    assert_eq!(manual.labels["participant"], "p-7");
    assert_eq!(manual.labels["block"], "alone");
    let shared = spec_of(&d.blocks[1], "p-7", "trust-1", Part::Block(1), 0);
    assert_eq!(
        shared.agent.and_then(|a| a.kind),
        Some(v1::agent_spec::Kind::ModelVersion("latest".into())),
        "a shared block without an agent plays the live shared policy"
    );
    assert_eq!(shared.labels["block_index"], "1");
    assert_eq!(
        shared.human_timeout.unwrap().seconds,
        2,
        "tick + grace: 2.4 s"
    );
    let watch = spec_of(&d.blocks[2], "p-7", "trust-1", Part::Block(2), 0);
    assert!(watch.human.is_none());
    assert_eq!(
        watch.agent.and_then(|a| a.kind),
        Some(v1::agent_spec::Kind::ModelVersion("pretrain".into()))
    );
}

#[test]
fn progress_walks_consent_practice_blocks_questionnaires_and_replays_cut_episodes() {
    let d = study(true);
    let order = order_for(&d, 1); // [1, 2, 0]
    let none = HashSet::new();
    let stage = |trials: &[(String, Part, u32, Played)], answered: &HashSet<Part>| {
        progress(&d, &order, true, trials, answered)
    };
    assert_eq!(
        progress(&d, &order, false, &[], &none).stage,
        v1::ParticipantStage::Consent
    );
    assert_eq!(stage(&[], &none).stage, v1::ParticipantStage::Practice);
    let t = |id: &str, b: Part, e: u32, p: Played| (id.to_owned(), b, e, p);
    let running = stage(&[t("a", Part::Practice, 0, Played::Running)], &none);
    assert_eq!(running.trial_id.as_deref(), Some("a"));
    // A cut practice is played again: no trial runs for it now.
    let cut = stage(&[t("a", Part::Practice, 0, Played::Cut)], &none);
    assert_eq!(
        (cut.stage, cut.trial_id),
        (v1::ParticipantStage::Practice, None)
    );
    let mut played = vec![
        t("a", Part::Practice, 0, Played::Cut),
        t("b", Part::Practice, 0, Played::Done),
    ];
    let first = stage(&played, &none);
    assert_eq!(
        (first.stage, first.block, first.episode),
        (v1::ParticipantStage::Block, Some(Part::Block(1)), 0),
        "the rotated order starts with block 1"
    );
    played.push(t("c", Part::Block(1), 0, Played::Done));
    let q = stage(&played, &none);
    assert_eq!(
        (q.stage, q.block),
        (v1::ParticipantStage::Questionnaire, Some(Part::Block(1)))
    );
    let answered: HashSet<Part> = [Part::Block(1)].into();
    assert_eq!(stage(&played, &answered).block, Some(Part::Block(2)));
    played.extend([
        t("d", Part::Block(2), 0, Played::Done),
        t("e", Part::Block(0), 0, Played::Done),
    ]);
    let answered: HashSet<Part> = [Part::Block(1), Part::Block(2)].into();
    let second = stage(&played, &answered);
    assert_eq!(
        (second.block, second.episode),
        (Some(Part::Block(0)), 1),
        "block 0 has two episodes"
    );
    played.push(t("f", Part::Block(0), 1, Played::Done));
    assert_eq!(
        stage(&played, &answered).stage,
        v1::ParticipantStage::Questionnaire
    );
    let all: HashSet<Part> = [Part::Block(0), Part::Block(1), Part::Block(2)].into();
    assert_eq!(stage(&played, &all).stage, v1::ParticipantStage::Finished);
}
