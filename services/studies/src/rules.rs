//! What a study definition may say, the trial each episode is, the order a
//! participant plays the blocks in, and where a participant is.

use std::collections::HashSet;
use std::time::Duration;

use tandem_datastore::study::{EpisodeTrial, ParticipantRow};
use tandem_orchestrator::TrialConfig;
use tandem_proto::v1;
use tandem_wire::study::{PARTICIPANT_PANELS, Part, TICK_MS, item_kind, questionnaire_of};
use tandem_wire::timestamp_from_micros;
use tandem_wire::trial::{AgentSource, HumanSource, TrialRequest};

use crate::error::Invalid;

/// Blocks in a study at most.
const MAX_BLOCKS: usize = 32;
/// Episodes in a block at most.
const MAX_EPISODES: u32 = 200;
/// Questionnaire items at most.
const MAX_ITEMS: usize = 50;
/// The longest text (consent, instructions, a question), in characters.
const MAX_TEXT: usize = 20_000;

fn invalid(what: &str, why: impl std::fmt::Display) -> Invalid {
    Invalid::new(what, why)
}

/// A name that labels data (a study, an item): 1 to 64 letters, digits,
/// `_` and `-`.
fn identifier(what: &str, value: &str) -> Result<(), Invalid> {
    let ok = (1..=64).contains(&value.len())
        && value
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if !ok {
        return Err(invalid(
            what,
            format!("{value:?}: 1 to 64 letters, digits, _ or -"),
        ));
    }
    Ok(())
}

fn text(what: &str, value: &str) -> Result<(), Invalid> {
    if value.chars().count() > MAX_TEXT {
        return Err(invalid(what, format!("longer than {MAX_TEXT} characters")));
    }
    Ok(())
}

/// Checks a definition: every block makes a trial the orchestrator would
/// start, every item a scale, the redirect an http(s) URL.
///
/// # Errors
/// [`Invalid`], naming the field.
pub fn validate(def: &v1::StudyDefinition) -> Result<(), Invalid> {
    identifier("name", &def.name)?;
    text("consent", &def.consent)?;
    text("instructions", &def.instructions)?;
    if def.blocks.is_empty() || def.blocks.len() > MAX_BLOCKS {
        return Err(invalid("blocks", format!("1 to {MAX_BLOCKS} blocks")));
    }
    let practice = def.practice.iter().map(|b| ("practice".to_owned(), b));
    let blocks = def
        .blocks
        .iter()
        .enumerate()
        .map(|(i, b)| (format!("blocks[{i}]"), b));
    for (what, block) in practice.chain(blocks) {
        validate_block(&what, block)?;
    }
    validate_items("questionnaire", &def.questionnaire)?;
    validate_items("final_questionnaire", &def.final_questionnaire)?;
    for (i, block) in def.blocks.iter().enumerate() {
        validate_items(&format!("blocks[{i}].questionnaire"), &block.questionnaire)?;
    }
    if def
        .practice
        .as_ref()
        .is_some_and(|p| !p.questionnaire.is_empty())
    {
        return Err(invalid(
            "practice.questionnaire",
            "no questionnaire follows the practice",
        ));
    }
    if let Some(panel) = def
        .participant_panels
        .iter()
        .find(|p| !PARTICIPANT_PANELS.contains(&p.as_str()))
    {
        return Err(invalid(
            "participant_panels",
            format!(
                "{panel:?} is not a panel (one of {})",
                PARTICIPANT_PANELS.join(", ")
            ),
        ));
    }
    if def.balanced && !def.counterbalance {
        return Err(invalid("balanced", "a balanced order needs counterbalance"));
    }
    if !def.redirect_url.is_empty() {
        let url = url::Url::parse(&def.redirect_url).map_err(|e| invalid("redirect_url", e))?;
        if !matches!(url.scheme(), "http" | "https") {
            return Err(invalid("redirect_url", "an http or https URL"));
        }
    }
    Ok(())
}

/// Checks the items of one questionnaire (`what` names it in the error).
fn validate_items(what: &str, items: &[v1::QuestionnaireItem]) -> Result<(), Invalid> {
    if items.len() > MAX_ITEMS {
        return Err(invalid(what, format!("at most {MAX_ITEMS} items")));
    }
    let mut ids = HashSet::new();
    for (i, item) in items.iter().enumerate() {
        let what = format!("{what}[{i}]");
        identifier(&format!("{what}.id"), &item.id)?;
        if !ids.insert(&item.id) {
            return Err(invalid(&what, format!("id {:?} twice", item.id)));
        }
        if item.text.trim().is_empty() {
            return Err(invalid(&what, "the question's text is empty"));
        }
        text(&what, &item.text)?;
        validate_kind(&what, item)?;
    }
    Ok(())
}

/// The most options a choice has, and the longest one.
const MAX_OPTIONS: usize = 20;
const MAX_OPTION: usize = 200;

/// Checks what an item's kind needs: a scale's ends, a choice's options,
/// and an attention check's answer among the answers the item takes.
fn validate_kind(what: &str, item: &v1::QuestionnaireItem) -> Result<(), Invalid> {
    let kind = item_kind(item);
    match kind {
        v1::ItemKind::Scale | v1::ItemKind::Unspecified => {
            if item.min >= item.max || item.max - item.min > 100 {
                return Err(invalid(
                    what,
                    format!(
                        "scale {}..{}: min below max, at most 100 apart",
                        item.min, item.max
                    ),
                ));
            }
            if !item.expect.is_empty()
                && !item
                    .expect
                    .parse::<u32>()
                    .is_ok_and(|n| (item.min..=item.max).contains(&n))
            {
                return Err(invalid(
                    what,
                    format!("expect {:?}: a number of the scale", item.expect),
                ));
            }
        }
        v1::ItemKind::Text => {
            if !item.options.is_empty() {
                return Err(invalid(what, "a text item has no options"));
            }
        }
        v1::ItemKind::Choice | v1::ItemKind::Choices => {
            if !(2..=MAX_OPTIONS).contains(&item.options.len()) {
                return Err(invalid(
                    what,
                    format!("a choice has 2 to {MAX_OPTIONS} options"),
                ));
            }
            let mut seen = HashSet::new();
            for option in &item.options {
                if option.trim().is_empty() || option.len() > MAX_OPTION {
                    return Err(invalid(
                        what,
                        format!("options: 1 to {MAX_OPTION} bytes each"),
                    ));
                }
                if !seen.insert(option) {
                    return Err(invalid(what, format!("option {option:?} twice")));
                }
            }
            if kind == v1::ItemKind::Choice
                && !item.expect.is_empty()
                && !item.options.contains(&item.expect)
            {
                return Err(invalid(
                    what,
                    format!("expect {:?}: one of the options", item.expect),
                ));
            }
        }
    }
    Ok(())
}

fn validate_block(what: &str, block: &v1::StudyBlock) -> Result<(), Invalid> {
    let mode = v1::StudyMode::try_from(block.mode).unwrap_or(v1::StudyMode::Unspecified);
    if mode == v1::StudyMode::Unspecified {
        return Err(invalid(what, "mode: manual, shared or watch"));
    }
    if block.name.trim().is_empty() || block.name.chars().count() > 64 {
        return Err(invalid(what, "a name of 1 to 64 characters"));
    }
    if block.episodes == 0 || block.episodes > MAX_EPISODES {
        return Err(invalid(what, format!("episodes: 1 to {MAX_EPISODES}")));
    }
    if block.tick_ms != 0 && !TICK_MS.contains(&u64::from(block.tick_ms)) {
        return Err(invalid(
            what,
            format!(
                "tick_ms: 0 (lockstep) or {} to {}",
                TICK_MS.start(),
                TICK_MS.end()
            ),
        ));
    }
    if mode == v1::StudyMode::Watch && block.tick_ms != 0 {
        return Err(invalid(what, "a watch block has no timing (nobody plays)"));
    }
    if mode == v1::StudyMode::Manual && !block.agent.is_empty() {
        return Err(invalid(what, "a manual block has no agent"));
    }
    if mode != v1::StudyMode::Manual && AgentSource::named(&block.agent) == Some(AgentSource::None)
    {
        return Err(invalid(
            what,
            "agent none: only a manual block has no agent",
        ));
    }
    if let Some(timeout) = block.human_timeout
        && Duration::try_from(timeout).is_err()
    {
        return Err(invalid(what, "human_timeout is negative"));
    }
    let grid = tandem_env::GridConfig::default();
    for (i, layout) in block.layouts.iter().enumerate() {
        let trees = layout
            .trees
            .iter()
            .map(|&t| u8::try_from(t).unwrap_or(u8::MAX))
            .collect();
        tandem_env::Layout::from_flat(&grid, trees)
            .map_err(|e| invalid(what, format!("layouts[{i}]: {e}")))?;
    }
    // Every episode's trial is one the orchestrator starts.
    let episodes = block.layouts.len().max(block.seeds.len()).max(1) as u32;
    for episode in 0..episodes.min(block.episodes) {
        let spec = spec_of(block, "participant", "study", Part::Block(0), episode);
        TrialConfig::from_proto(&spec, 0).map_err(|e| invalid(what, e.to_string()))?;
    }
    Ok(())
}

/// The trial of `episode` of `block` (part `block_index` of the study) for participant `code`: its operator is the code, and
/// labels tie it to the study.
pub fn spec_of(
    block: &v1::StudyBlock,
    code: &str,
    study: &str,
    block_index: Part,
    episode: u32,
) -> v1::TrialSpec {
    let mode = v1::StudyMode::try_from(block.mode).unwrap_or(v1::StudyMode::Unspecified);
    let human = if mode == v1::StudyMode::Watch {
        HumanSource::None
    } else {
        HumanSource::Client(code.to_owned())
    };
    let agent = match mode {
        v1::StudyMode::Manual => AgentSource::None,
        _ => AgentSource::named(&block.agent).unwrap_or_else(|| AgentSource::default_for(&human)),
    };
    let request = TrialRequest::new(&human, &agent);
    let request = if block.tick_ms > 0 {
        request.realtime(u64::from(block.tick_ms))
    } else {
        // A negative timeout is refused by `validate_block` before any
        // trial of the block is asked for.
        request.lockstep(block.human_timeout.and_then(|d| Duration::try_from(d).ok()))
    };
    let pick = |n: usize| (episode as usize) % n.max(1);
    let layout =
        (!block.layouts.is_empty()).then(|| block.layouts[pick(block.layouts.len())].clone());
    let seed =
        (layout.is_none() && !block.seeds.is_empty()).then(|| block.seeds[pick(block.seeds.len())]);
    request
        .layout(layout)
        .seed(seed)
        .assist(block.assist)
        .record(true)
        .record_suggestion(mode == v1::StudyMode::Manual)
        .labels([
            ("source", "study"),
            ("study", study),
            ("participant", code),
            ("operator", code),
            ("block", &block.name),
        ])
        .label("block_index", block_index.number().to_string())
        .label("episode", episode.to_string())
        .operator_assist(mode == v1::StudyMode::Shared && block.adjustable)
        .time_scale(block.time_scale)
        .build()
}

/// The order participant number `index` plays the blocks in: as defined;
/// counterbalanced, rotated by `index` (a Latin square: over any `n`
/// consecutive participants each of the `n` blocks comes at each place
/// once); balanced, row `index` of a Williams design (also each block right
/// after each other block once over any `n` consecutive participants, for
/// an odd `n` twice over `2n`: the rows and then the rows reversed).
pub fn order_for(def: &v1::StudyDefinition, index: u32) -> Vec<u32> {
    let n = def.blocks.len() as u32;
    if !def.counterbalance || n == 0 {
        return (0..n).collect();
    }
    if !def.balanced {
        return (0..n).map(|k| (k + index) % n).collect();
    }
    // The first row 0, 1, n−1, 2, n−2, …; row r adds r to every place.
    let first = |k: u32| match k {
        0 => 0,
        k if k % 2 == 1 => k.div_ceil(2),
        k => n - k / 2,
    };
    let rows = if n % 2 == 0 { n } else { 2 * n };
    let r = index % rows;
    let mut order: Vec<u32> = (0..n).map(|k| (first(k) + r % n) % n).collect();
    if r >= n {
        order.reverse();
    }
    order
}

/// How one of a participant's trials stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Played {
    /// Running (or starting: its record is not written yet).
    Running,
    /// Ended by the rules: its episode is played.
    Done,
    /// Stopped or interrupted: its episode is played again.
    Cut,
}

/// Where a participant is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Progress {
    /// The stage.
    pub stage: v1::ParticipantStage,
    /// The part due, in the practice, block and questionnaire stages.
    pub block: Option<Part>,
    /// The episode due, in the practice and block stages.
    pub episode: u32,
    /// The episode's trial, while it runs.
    pub trial_id: Option<String>,
}

impl Progress {
    /// The wire form of the participant `row` who is here, with their
    /// trials.
    pub fn participant(&self, row: &ParticipantRow, trials: &[EpisodeTrial]) -> v1::Participant {
        v1::Participant {
            code: row.code.clone(),
            study: row.study.clone(),
            index: row.index,
            order: row.order.clone(),
            stage: self.stage as i32,
            block: match self.block {
                Some(Part::Block(b)) => Some(b),
                _ => None,
            },
            episode: self.episode,
            trial_id: self.trial_id.clone().unwrap_or_default(),
            trial_ids: trials.iter().map(|t| t.trial_id.clone()).collect(),
            created: Some(timestamp_from_micros(row.created_us)),
            consented: row.consented_us.map(timestamp_from_micros),
            finished: row.finished_us.map(timestamp_from_micros),
            recruited: row.recruitment_hash.is_some(),
            withdrawn: row.withdrawn_us.map(timestamp_from_micros),
        }
    }
}

/// Where a participant is, from what the datastore holds: whether they
/// consented, their trials (id, block, episode, how it stands) and the
/// blocks whose questionnaire they answered.
pub fn progress(
    def: &v1::StudyDefinition,
    order: &[u32],
    consented: bool,
    trials: &[(String, Part, u32, Played)],
    answered: &HashSet<Part>,
) -> Progress {
    let at = |stage, block, episode, trial_id| Progress {
        stage,
        block,
        episode,
        trial_id,
    };
    if !consented {
        return at(v1::ParticipantStage::Consent, None, 0, None);
    }
    let practice = def.practice.as_ref().map(|b| (Part::Practice, b));
    let blocks = order
        .iter()
        .filter_map(|&i| def.blocks.get(i as usize).map(|b| (Part::Block(i), b)));
    for (index, block) in practice.into_iter().chain(blocks) {
        for episode in 0..block.episodes {
            let of_episode = trials
                .iter()
                .filter(|(_, b, e, _)| *b == index && *e == episode);
            if of_episode.clone().any(|t| t.3 == Played::Done) {
                continue;
            }
            let running = of_episode.clone().find(|t| t.3 == Played::Running);
            let stage = if index == Part::Practice {
                v1::ParticipantStage::Practice
            } else {
                v1::ParticipantStage::Block
            };
            return at(stage, Some(index), episode, running.map(|t| t.0.clone()));
        }
        if !questionnaire_of(def, index).is_empty() && !answered.contains(&index) {
            return at(v1::ParticipantStage::Questionnaire, Some(index), 0, None);
        }
    }
    if !def.final_questionnaire.is_empty() && !answered.contains(&Part::Final) {
        return at(
            v1::ParticipantStage::Questionnaire,
            Some(Part::Final),
            0,
            None,
        );
    }
    at(v1::ParticipantStage::Finished, None, 0, None)
}

#[cfg(test)]
mod tests;
