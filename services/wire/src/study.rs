//! The JSON form of a study definition (`tandem.v1.StudyDefinition`): what
//! a researcher writes in a file for `tandem study create`, pastes on the
//! research page, and finds as `study.json` in an export. Field names as
//! the lobby's trial request (`c1`, `tick_ms`, `human_timeout_ms`, …);
//! every field but `name` and `blocks` may be left out.

use std::ops::RangeInclusive;

use serde::{Deserialize, Serialize};

use tandem_proto::names::from_name;
use tandem_proto::v1;

/// A real-time step period's bounds (ms), for the lobby's trials and a
/// study's blocks alike.
pub const TICK_MS: RangeInclusive<u64> = 100..=5000;

/// What a preview participant's code starts with (`Studies/Preview`): the
/// orchestrator keeps such a participant in memory only, and the pages say
/// it is a preview.
pub const PREVIEW_PREFIX: &str = "preview-";

/// A study definition as JSON.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StudyJson {
    /// Letters, digits, `_` and `-`.
    pub name: String,
    /// Shown before anything else; the participant agrees to it.
    pub consent: String,
    /// Shown after the consent.
    pub instructions: String,
    /// Played first, with hints; no questionnaire after it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub practice: Option<BlockJson>,
    /// The blocks, in order.
    pub blocks: Vec<BlockJson>,
    /// Asked after each block.
    pub questionnaire: Vec<ItemJson>,
    /// Asked once, after the last block.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub final_questionnaire: Vec<ItemJson>,
    /// Rotate the blocks' order per participant.
    pub counterbalance: bool,
    /// With `counterbalance`: a balanced Latin square (Williams), not a
    /// rotation.
    pub balanced: bool,
    /// Shown on the finish page.
    pub completion_code: String,
    /// The finish page sends the participant there.
    pub redirect_url: String,
    /// The play screen's panels a participant sees besides the grid, the
    /// pad, the score and the practice's hints: any of [`PARTICIPANT_PANELS`].
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub participant_panels: Vec<String>,
}

/// The play screen's panels a study may show its participants (none by
/// default): the last step, the trial's id, the rewards' parts, the crane's
/// motion, z1 and the event log.
pub const PARTICIPANT_PANELS: [&str; 6] = ["step", "trial", "rewards", "crane", "z1", "events"];

/// One block of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BlockJson {
    /// Names the block in the page and the data.
    pub name: String,
    /// `manual`, `shared` or `watch`.
    pub mode: String,
    /// The grid reward's weight.
    pub c1: f64,
    /// The agent reward's weight.
    pub c2: f64,
    /// Whether a human action may override the agent's.
    pub override_enabled: bool,
    /// The override's probability.
    pub override_probability: f64,
    /// Shared: the participant may change the settings.
    pub adjustable: bool,
    /// Real-time steps every this many ms; 0 lockstep.
    pub tick_ms: u32,
    /// Lockstep: no action after this long counts as none (0 waits).
    pub human_timeout_ms: u64,
    /// Real time: pace by the crane's machine time times this.
    pub time_scale: f64,
    /// A model version or `planner`; empty for the mode's default.
    pub agent: String,
    /// Layout seeds, episode by episode (cycled).
    pub seeds: Vec<u64>,
    /// Explicit layouts (each a tree count per cell), cycled.
    pub layouts: Vec<Vec<u32>>,
    /// Episodes in the block.
    pub episodes: u32,
    /// Asked after this block instead of the study's questionnaire.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub questionnaire: Vec<ItemJson>,
}

impl Default for BlockJson {
    fn default() -> Self {
        Self {
            name: String::new(),
            mode: String::new(),
            c1: tandem_env::AssistConfig::default().c1,
            c2: tandem_env::AssistConfig::default().c2,
            override_enabled: false,
            override_probability: 0.0,
            adjustable: false,
            tick_ms: 0,
            human_timeout_ms: 0,
            time_scale: 0.0,
            agent: String::new(),
            seeds: Vec::new(),
            layouts: Vec::new(),
            episodes: 1,
            questionnaire: Vec::new(),
        }
    }
}

/// One questionnaire item: an integer scale (the default), free text, or
/// one or several options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ItemJson {
    /// Names the answer in the data.
    pub id: String,
    /// The question.
    pub text: String,
    /// `scale` (the default), `text`, `choice` (one option) or `choices`
    /// (any of them).
    #[serde(skip_serializing_if = "ItemKindJson::is_scale")]
    pub kind: ItemKindJson,
    /// The scale's lowest answer.
    pub min: u32,
    /// The scale's highest answer.
    pub max: u32,
    /// What the lowest means.
    pub min_label: String,
    /// What the highest means.
    pub max_label: String,
    /// A choice's options.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub options: Vec<String>,
    /// An attention check's expected answer.
    #[serde(skip_serializing_if = "String::is_empty")]
    pub expect: String,
}

impl Default for ItemJson {
    fn default() -> Self {
        Self {
            id: String::new(),
            text: String::new(),
            kind: ItemKindJson::Scale,
            min: 1,
            max: 7,
            min_label: String::new(),
            max_label: String::new(),
            options: Vec::new(),
            expect: String::new(),
        }
    }
}

impl From<&ItemJson> for v1::QuestionnaireItem {
    fn from(i: &ItemJson) -> Self {
        Self {
            id: i.id.clone(),
            text: i.text.clone(),
            min: i.min,
            max: i.max,
            min_label: i.min_label.clone(),
            max_label: i.max_label.clone(),
            kind: i.kind.wire() as i32,
            options: i.options.clone(),
            expect: i.expect.clone(),
        }
    }
}

impl From<&v1::QuestionnaireItem> for ItemJson {
    fn from(i: &v1::QuestionnaireItem) -> Self {
        Self {
            id: i.id.clone(),
            text: i.text.clone(),
            kind: ItemKindJson::of(item_kind(i)),
            min: i.min,
            max: i.max,
            min_label: i.min_label.clone(),
            max_label: i.max_label.clone(),
            options: i.options.clone(),
            expect: i.expect.clone(),
        }
    }
}

/// A questionnaire item's kind as JSON names it (another name is refused
/// when the definition is read).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ItemKindJson {
    /// An integer scale from `min` to `max`.
    #[default]
    Scale,
    /// Free text.
    Text,
    /// One of the options.
    Choice,
    /// Any of the options.
    Choices,
}

impl ItemKindJson {
    fn is_scale(&self) -> bool {
        *self == Self::Scale
    }

    fn wire(self) -> v1::ItemKind {
        match self {
            Self::Scale => v1::ItemKind::Scale,
            Self::Text => v1::ItemKind::Text,
            Self::Choice => v1::ItemKind::Choice,
            Self::Choices => v1::ItemKind::Choices,
        }
    }

    fn of(kind: v1::ItemKind) -> Self {
        match kind {
            v1::ItemKind::Text => Self::Text,
            v1::ItemKind::Choice => Self::Choice,
            v1::ItemKind::Choices => Self::Choices,
            v1::ItemKind::Scale | v1::ItemKind::Unspecified => Self::Scale,
        }
    }
}

/// An item's kind, with an unset one as the scale it means.
pub fn item_kind(item: &v1::QuestionnaireItem) -> v1::ItemKind {
    match v1::ItemKind::try_from(item.kind).unwrap_or(v1::ItemKind::Unspecified) {
        v1::ItemKind::Unspecified => v1::ItemKind::Scale,
        kind => kind,
    }
}

fn millis(ms: u64) -> Option<prost_types::Duration> {
    (ms > 0).then(|| crate::duration_from_millis(ms))
}

fn to_millis(d: Option<&prost_types::Duration>) -> u64 {
    d.map_or(0, crate::millis_of_duration)
}

impl From<&BlockJson> for v1::StudyBlock {
    fn from(b: &BlockJson) -> Self {
        Self {
            name: b.name.clone(),
            mode: from_name::<v1::StudyMode>(&b.mode) as i32,
            assist: Some(v1::AssistSettings {
                c1: b.c1,
                c2: b.c2,
                override_enabled: b.override_enabled,
                override_probability: b.override_probability,
                r1_scale: v1::R1Scale::Unspecified as i32,
            }),
            adjustable: b.adjustable,
            tick_ms: b.tick_ms,
            human_timeout: millis(b.human_timeout_ms),
            time_scale: b.time_scale,
            agent: b.agent.clone(),
            seeds: b.seeds.clone(),
            layouts: b
                .layouts
                .iter()
                .map(|trees| v1::Layout {
                    trees: trees.clone(),
                })
                .collect(),
            episodes: b.episodes,
            questionnaire: b.questionnaire.iter().map(Into::into).collect(),
        }
    }
}

impl From<&v1::StudyBlock> for BlockJson {
    fn from(b: &v1::StudyBlock) -> Self {
        let assist = b.assist.unwrap_or_default();
        Self {
            name: b.name.clone(),
            mode: tandem_proto::names::name_of::<v1::StudyMode>(b.mode),
            c1: assist.c1,
            c2: assist.c2,
            override_enabled: assist.override_enabled,
            override_probability: assist.override_probability,
            adjustable: b.adjustable,
            tick_ms: b.tick_ms,
            human_timeout_ms: to_millis(b.human_timeout.as_ref()),
            time_scale: b.time_scale,
            agent: b.agent.clone(),
            seeds: b.seeds.clone(),
            layouts: b.layouts.iter().map(|l| l.trees.clone()).collect(),
            episodes: b.episodes,
            questionnaire: b.questionnaire.iter().map(Into::into).collect(),
        }
    }
}

/// `From` both ways between a JSON type and its wire message, whose fields
/// have the same names: `clone` ones are copied, `each` ones (lists) and
/// `optional` ones converted element by element.
macro_rules! mirror {
    ($json:ty, $wire:ty, clone [$($c:ident),*], each [$($e:ident),*], optional [$($o:ident),*]) => {
        impl From<&$json> for $wire {
            fn from(x: &$json) -> Self {
                Self {
                    $($c: x.$c.clone(),)*
                    $($e: x.$e.iter().map(Into::into).collect(),)*
                    $($o: x.$o.as_ref().map(Into::into),)*
                }
            }
        }
        impl From<&$wire> for $json {
            fn from(x: &$wire) -> Self {
                Self {
                    $($c: x.$c.clone(),)*
                    $($e: x.$e.iter().map(Into::into).collect(),)*
                    $($o: x.$o.as_ref().map(Into::into),)*
                }
            }
        }
    };
}

mirror!(StudyJson, v1::StudyDefinition,
    clone [name, consent, instructions, counterbalance, balanced, completion_code, redirect_url, participant_panels],
    each [blocks, questionnaire, final_questionnaire], optional [practice]);

/// The part of a study a datum belongs to (a trial, an event, an answer):
/// the practice, one of the definition's blocks, or the final
/// questionnaire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Part {
    /// The practice block.
    Practice,
    /// Block `n` of the definition's `blocks`.
    Block(u32),
    /// The final questionnaire.
    Final,
}

impl Part {
    /// The practice's number in the tables and the export.
    const PRACTICE: i32 = -1;
    /// The final questionnaire's number in the tables and the export.
    const FINAL: i32 = -2;

    /// The number the tables and the export keep: a block's index, −1 for
    /// the practice, −2 for the final questionnaire.
    pub fn number(self) -> i32 {
        match self {
            Self::Practice => Self::PRACTICE,
            Self::Block(n) => i32::try_from(n).unwrap_or(i32::MAX),
            Self::Final => Self::FINAL,
        }
    }

    /// The part numbered `n` ([`Part::number`]), if there is one.
    pub fn from_number(n: i32) -> Option<Self> {
        match n {
            Self::PRACTICE => Some(Self::Practice),
            Self::FINAL => Some(Self::Final),
            n => u32::try_from(n).ok().map(Self::Block),
        }
    }
}

/// What is asked after `part`: after a block, the block's own
/// questionnaire, else the study's; the final questionnaire; nothing after
/// the practice (or after a block the definition does not have).
pub fn questionnaire_of(def: &v1::StudyDefinition, part: Part) -> &[v1::QuestionnaireItem] {
    match part {
        Part::Final => &def.final_questionnaire,
        Part::Practice => &[],
        Part::Block(b) => match def.blocks.get(b as usize) {
            Some(b) if !b.questionnaire.is_empty() => &b.questionnaire,
            Some(_) => &def.questionnaire,
            None => &[],
        },
    }
}

/// The short name of a participant's stage (`consent`, `practice`, `block`,
/// `questionnaire`, `finished`).
pub fn stage_name(stage: i32) -> String {
    tandem_proto::names::name_of::<v1::ParticipantStage>(stage)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn item_kinds_survive_json_and_the_wire_and_an_unknown_one_is_refused() {
        let text = r#"{"name": "kinds", "blocks": [{"name": "a", "mode": "manual"}],
            "questionnaire": [{"id": "trust", "text": "Trust?"},
                {"id": "why", "kind": "text", "text": "Why?"},
                {"id": "check", "kind": "choice", "text": "Pick b", "options": ["a", "b"], "expect": "b"},
                {"id": "used", "kind": "choices", "text": "With?", "options": ["keys", "pad"]}]}"#;
        let json: StudyJson = serde_json::from_str(text).unwrap();
        let wire = v1::StudyDefinition::from(&json);
        let kinds: Vec<v1::ItemKind> = wire.questionnaire.iter().map(item_kind).collect();
        assert_eq!(
            kinds,
            [
                v1::ItemKind::Scale,
                v1::ItemKind::Text,
                v1::ItemKind::Choice,
                v1::ItemKind::Choices
            ]
        );
        assert_eq!(wire.questionnaire[2].expect, "b");
        assert_eq!(StudyJson::from(&wire), json);
        let back = serde_json::to_value(StudyJson::from(&wire)).unwrap();
        assert!(
            back["questionnaire"][0].get("kind").is_none(),
            "a scale says no kind"
        );
        let slider = text.replace(r#""kind": "text""#, r#""kind": "slider""#);
        let e = serde_json::from_str::<StudyJson>(&slider).unwrap_err();
        assert!(e.to_string().contains("slider"), "{e}");
    }

    #[test]
    fn a_definition_survives_json_and_the_wire() {
        let text = r#"{"name": "trust", "consent": "ok?", "counterbalance": true, "balanced": true,
            "practice": {"name": "try", "mode": "shared", "seeds": [3]},
            "blocks": [{"name": "alone", "mode": "manual", "episodes": 2, "human_timeout_ms": 1500},
                       {"name": "with", "mode": "shared", "c2": 4.5, "tick_ms": 400, "layouts": [[1, 0, 2]],
                        "questionnaire": [{"id": "agent", "text": "Did it help?"}]}],
            "questionnaire": [{"id": "trust", "text": "Trust?", "max": 5}],
            "final_questionnaire": [{"id": "prefer", "text": "Alone (1) or with it (2)?", "max": 2}]}"#;
        let json: StudyJson = serde_json::from_str(text).unwrap();
        assert_eq!(json.blocks[1].c1, 10.0, "c1 defaults to 10");
        assert_eq!(json.questionnaire[0].min, 1);
        let wire = v1::StudyDefinition::from(&json);
        assert_eq!(wire.blocks[0].mode, v1::StudyMode::Manual as i32);
        assert_eq!(wire.blocks[0].human_timeout.unwrap().nanos, 500_000_000);
        assert_eq!(wire.blocks[1].layouts[0].trees, vec![1, 0, 2]);
        let of = |part| questionnaire_of(&wire, part);
        assert_eq!(of(Part::Block(0))[0].id, "trust", "the study's");
        assert_eq!(of(Part::Block(1))[0].id, "agent", "the block's own");
        assert_eq!(of(Part::Final)[0].id, "prefer");
        assert!(of(Part::Practice).is_empty());
        assert!(of(Part::Block(7)).is_empty(), "a block the study lacks");
        assert_eq!(StudyJson::from(&wire), json);
    }

    #[test]
    fn an_unknown_field_is_refused_by_name() {
        let e = serde_json::from_str::<StudyJson>(r#"{"name": "x", "blocks": [{"epsiodes": 2}]}"#)
            .unwrap_err();
        assert!(e.to_string().contains("epsiodes"), "{e}");
    }

    #[test]
    fn a_part_keeps_its_number_and_only_known_numbers_are_parts() {
        for part in [Part::Practice, Part::Final, Part::Block(0), Part::Block(31)] {
            assert_eq!(Part::from_number(part.number()), Some(part));
        }
        assert_eq!(Part::Practice.number(), -1);
        assert_eq!(Part::Final.number(), -2);
        assert_eq!(Part::Block(3).number(), 3);
        assert_eq!(Part::from_number(-3), None);
        // The practice comes first, the final questionnaire last.
        assert!(Part::Practice < Part::Block(0) && Part::Block(9) < Part::Final);
    }
}
