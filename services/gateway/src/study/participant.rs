//! The participant's JSON API, under `/api/v1/participants/{code}`: where
//! the participant is, and their moves (consent, the episode's trial, the
//! questionnaire's answers). The code of the link is the credential: these
//! routes need no login.

use std::collections::HashMap;

use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use tandem_proto::names::name_of;
use tandem_proto::v1;
use tandem_proto::v1::advance_request::Move;
use tandem_wire::study::{ItemJson, PREVIEW_PREFIX, Part, questionnaire_of, stage_name};

use crate::Gateway;
use crate::api::ApiError;
use crate::protocol::Timing;
use crate::view::TrialView;

/// The block a participant is in, as the page shows it.
#[derive(Debug, Serialize)]
pub struct BlockView {
    /// Its name.
    pub name: String,
    /// `manual`, `shared` or `watch`.
    pub mode: String,
    /// Real-time steps every this many ms; 0 lockstep.
    pub tick_ms: u32,
    /// Its episodes.
    pub episodes: u32,
    /// Whether this is the practice.
    pub practice: bool,
}

/// Where a participant is, with what the page needs to show there.
#[derive(Debug, Serialize)]
pub struct ParticipantView {
    /// The code.
    pub code: String,
    /// The study's name.
    pub study: String,
    /// `consent`, `practice`, `block`, `questionnaire` or `finished`.
    pub stage: String,
    /// The consent text.
    pub consent: String,
    /// The instructions.
    pub instructions: String,
    /// The block due (practice and block stages) or just played
    /// (questionnaire).
    pub block: Option<BlockView>,
    /// Blocks (not the practice) in the study, and how many are behind.
    pub blocks_total: usize,
    /// See `blocks_total`.
    pub blocks_done: usize,
    /// The episode due (0-based).
    pub episode: u32,
    /// The episode's trial while it runs.
    pub trial_id: Option<String>,
    /// The questionnaire (in its stage).
    pub questionnaire: Vec<ItemJson>,
    /// The finish page's code (once finished).
    pub completion_code: Option<String>,
    /// Where the finish page sends the participant (once finished).
    pub redirect_url: Option<String>,
    /// Every trial they played, oldest first.
    pub trials: Vec<String>,
    /// The play screen's panels the study shows its participants besides
    /// the grid, the pad and the score (`tandem_wire::study::PARTICIPANT_PANELS`).
    pub panels: Vec<String>,
    /// A researcher's preview: nothing is recorded.
    pub preview: bool,
}

fn block_view(b: &v1::StudyBlock, practice: bool) -> BlockView {
    BlockView {
        name: b.name.clone(),
        mode: name_of::<v1::StudyMode>(b.mode),
        tick_ms: b.tick_ms,
        episodes: b.episodes,
        practice,
    }
}

/// The page's view of `p` in `study`.
pub fn view(p: &v1::Participant, study: &v1::StudyDefinition) -> ParticipantView {
    let stage = v1::ParticipantStage::try_from(p.stage).unwrap_or_default();
    let finished = stage == v1::ParticipantStage::Finished;
    let block = match stage {
        v1::ParticipantStage::Practice => study.practice.as_ref().map(|b| block_view(b, true)),
        v1::ParticipantStage::Block | v1::ParticipantStage::Questionnaire => p
            .block
            .and_then(|b| study.blocks.get(b as usize))
            .map(|b| block_view(b, false)),
        _ => None,
    };
    let at = p
        .block
        .and_then(|b| p.order.iter().position(|&o| o == b))
        .unwrap_or(0);
    let blocks_done = match stage {
        v1::ParticipantStage::Finished => study.blocks.len(),
        v1::ParticipantStage::Questionnaire if p.block.is_none() => study.blocks.len(),
        v1::ParticipantStage::Questionnaire => at + 1,
        v1::ParticipantStage::Block => at,
        _ => 0,
    };
    ParticipantView {
        code: p.code.clone(),
        study: p.study.clone(),
        stage: stage_name(p.stage),
        consent: study.consent.clone(),
        instructions: study.instructions.clone(),
        block,
        blocks_total: study.blocks.len(),
        blocks_done,
        episode: p.episode,
        trial_id: Some(p.trial_id.clone()).filter(|t| !t.is_empty()),
        // At the questionnaire stage no block means the final one.
        questionnaire: if stage == v1::ParticipantStage::Questionnaire {
            let part = p.block.map_or(Part::Final, Part::Block);
            questionnaire_of(study, part)
                .iter()
                .map(Into::into)
                .collect()
        } else {
            Vec::new()
        },
        completion_code: finished.then(|| study.completion_code.clone()),
        redirect_url: Some(study.redirect_url.clone()).filter(|u| finished && !u.is_empty()),
        trials: p.trial_ids.clone(),
        panels: study.participant_panels.clone(),
        preview: p.code.starts_with(PREVIEW_PREFIX),
    }
}

/// Notes a study participant's page joining (`connected`) or leaving
/// their running trial, for the export's `resumed` and `disconnected`
/// events. Nothing for a trial that is not a participant's. The note owns
/// what it needs, so that a join can send it off in the background (no
/// step waits on it) while a leave waits for it: a page that comes back
/// then finds its leaving noted.
pub fn presence(
    gw: &Gateway,
    trial: &v1::Trial,
    connected: bool,
) -> impl Future<Output = ()> + Send + 'static {
    let code = trial
        .spec
        .as_ref()
        .and_then(|s| s.labels.get("participant"))
        .cloned();
    let (gw, trial_id) = (gw.clone(), trial.id.clone());
    async move {
        let Some(code) = code else {
            return;
        };
        let note = v1::AdvanceRequest {
            code,
            r#move: Some(Move::Presence(v1::Presence {
                trial_id,
                connected,
            })),
        };
        if let Err(e) = gw.studies().advance(note).await {
            tracing::warn!(error = %e.message(), "a participant's presence was not noted");
        }
    }
}

/// A participant and their study's definition.
async fn load(
    gw: &Gateway,
    code: &str,
) -> Result<(v1::Participant, v1::StudyDefinition), ApiError> {
    let p = gw
        .studies()
        .get_participant(v1::GetParticipantRequest {
            code: code.to_owned(),
        })
        .await?
        .into_inner();
    let study = definition(gw, &p.study).await?;
    Ok((p, study))
}

async fn definition(gw: &Gateway, study: &str) -> Result<v1::StudyDefinition, ApiError> {
    Ok(gw
        .studies()
        .get_study(v1::GetStudyRequest {
            name: study.to_owned(),
        })
        .await?
        .into_inner()
        .definition
        .unwrap_or_default())
}

/// Makes `the_move` for participant `code`: where they are after it, and
/// the episode's trial after a start.
async fn advance(
    gw: &Gateway,
    code: &str,
    the_move: Move,
) -> Result<(ParticipantView, Option<v1::Trial>), ApiError> {
    let advanced = gw
        .studies()
        .advance(v1::AdvanceRequest {
            code: code.to_owned(),
            r#move: Some(the_move),
        })
        .await?
        .into_inner();
    let p = advanced.participant.unwrap_or_default();
    let study = definition(gw, &p.study).await?;
    Ok((view(&p, &study), advanced.trial))
}

/// `GET /api/v1/participants/{code}`.
pub async fn get(
    State(gw): State<Gateway>,
    Path(code): Path<String>,
) -> Result<Json<ParticipantView>, ApiError> {
    let (p, study) = load(&gw, &code).await?;
    Ok(Json(view(&p, &study)))
}

/// The consent, with the recruitment platform's id when the link had one.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConsentBody {
    /// The id (stored only as a salted hash).
    #[serde(default)]
    pub recruitment_id: Option<String>,
}

/// `POST /api/v1/participants/{code}/consent`.
pub async fn consent(
    State(gw): State<Gateway>,
    Path(code): Path<String>,
    body: Result<Json<ConsentBody>, JsonRejection>,
) -> Result<Json<ParticipantView>, ApiError> {
    let Json(body) = body?;
    let consent = v1::Consent {
        recruitment_id: body.recruitment_id.unwrap_or_default(),
    };
    Ok(Json(advance(&gw, &code, Move::Consent(consent)).await?.0))
}

/// An episode's trial, ready to play (or watch).
#[derive(Debug, Serialize)]
pub struct Episode {
    /// Where the participant is now.
    pub participant: ParticipantView,
    /// The trial.
    pub trial: TrialView,
    /// Opens the trial's human slot; absent in a watch block.
    pub token: Option<String>,
    /// How the page takes the participant's keys.
    pub timing: Timing,
}

/// `POST /api/v1/participants/{code}/episode`: the episode due (its trial
/// while it runs, so a reloaded page rejoins it).
pub async fn episode(
    State(gw): State<Gateway>,
    Path(code): Path<String>,
) -> Result<Json<Episode>, ApiError> {
    let (participant, trial) = advance(&gw, &code, Move::Start(v1::StartEpisode {})).await?;
    let Some(mut trial) = trial else {
        return Err(ApiError::new(
            StatusCode::BAD_GATEWAY,
            "the orchestrator started no trial for the episode",
        ));
    };
    // A trial another orchestrator of the datastore runs comes as its id
    // alone: GetTrial finds it there.
    if trial.spec.is_none() {
        trial = gw
            .orchestrator()
            .get_trial(v1::GetTrialRequest { id: trial.id })
            .await?
            .into_inner();
    }
    let tick_ms = participant.block.as_ref().map_or(0, |b| b.tick_ms);
    let timing = if tick_ms > 0 {
        Timing::Realtime {
            tick_ms: u64::from(tick_ms),
        }
    } else {
        Timing::Lockstep
    };
    let watch = participant
        .block
        .as_ref()
        .is_some_and(|b| b.mode == "watch");
    let token = if watch {
        None
    } else {
        Some(gw.claims().grant_or_renew(&trial.id, &code, timing)?)
    };
    Ok(Json(Episode {
        participant,
        trial: TrialView::new(&trial),
        token,
        timing,
    }))
}

/// The questionnaire's answers.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnswersBody {
    /// Item id → answer.
    pub answers: HashMap<String, AnswerJson>,
}

/// One item's answer: a scale's number, a text or an option, or the
/// options picked.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub enum AnswerJson {
    /// A scale's number.
    Number(u32),
    /// A text item's text, or a choice's option.
    Text(String),
    /// A multiple choice's options.
    Picked(Vec<String>),
}

/// `POST /api/v1/participants/{code}/answers`.
pub async fn answers(
    State(gw): State<Gateway>,
    Path(code): Path<String>,
    body: Result<Json<AnswersBody>, JsonRejection>,
) -> Result<Json<ParticipantView>, ApiError> {
    let Json(body) = body?;
    let mut answers = v1::Answers::default();
    for (item, answer) in body.answers {
        match answer {
            AnswerJson::Number(n) => {
                answers.values.insert(item, n);
            }
            AnswerJson::Text(t) => {
                answers.texts.insert(item, t);
            }
            AnswerJson::Picked(p) => {
                let picked = serde_json::to_string(&p).unwrap_or_default();
                answers.texts.insert(item, picked);
            }
        }
    }
    Ok(Json(advance(&gw, &code, Move::Answers(answers)).await?.0))
}

/// `POST /api/v1/participants/{code}/withdraw`: the participant withdraws
/// (their running trial ends, nothing more is asked); the view, at stage
/// `withdrawn`.
pub async fn withdraw(
    State(gw): State<Gateway>,
    Path(code): Path<String>,
) -> Result<Json<ParticipantView>, ApiError> {
    let moved = advance(&gw, &code, Move::Withdraw(v1::Withdraw {})).await?;
    Ok(Json(moved.0))
}

/// One of the participant's past trials.
#[derive(Debug, Serialize)]
pub struct PastTrial {
    /// The trial.
    #[serde(flatten)]
    pub trial: TrialView,
    /// Its block's name.
    pub block: String,
}

/// `GET /api/v1/participants/{code}/trials`: the trials they played, to
/// replay.
pub async fn trials(
    State(gw): State<Gateway>,
    Path(code): Path<String>,
) -> Result<Json<HashMap<&'static str, Vec<PastTrial>>>, ApiError> {
    let (p, _) = load(&gw, &code).await?;
    let mut out = Vec::new();
    for id in &p.trial_ids {
        let trial = gw
            .orchestrator()
            .get_trial(v1::GetTrialRequest { id: id.clone() })
            .await?
            .into_inner();
        let block = trial
            .spec
            .as_ref()
            .and_then(|s| s.labels.get("block").cloned())
            .unwrap_or_default();
        out.push(PastTrial {
            trial: TrialView::new(&trial),
            block,
        });
    }
    Ok(Json(HashMap::from([("trials", out)])))
}

/// Whether `trial` is one of participant `code`'s (a participant's page
/// replays only its own trials when the gateway has logins).
pub async fn owns(gw: &Gateway, code: &str, trial: &str) -> bool {
    gw.studies()
        .get_participant(v1::GetParticipantRequest {
            code: code.to_owned(),
        })
        .await
        .is_ok_and(|p| p.into_inner().trial_ids.iter().any(|t| t == trial))
}

#[cfg(test)]
mod tests {
    use tandem_wire::study::StudyJson;

    use super::*;

    #[test]
    fn the_questionnaire_shown_is_the_blocks_own_else_the_studys_and_last_the_final() {
        let json: StudyJson = serde_json::from_value(serde_json::json!({
            "name": "asks",
            "blocks": [
                {"name": "alone", "mode": "manual"},
                {"name": "with", "mode": "shared",
                 "questionnaire": [{"id": "agent", "text": "Did it help?"}]}
            ],
            "questionnaire": [{"id": "trust", "text": "Trust?"}],
            "final_questionnaire": [{"id": "prefer", "text": "Which did you prefer?"}]
        }))
        .unwrap();
        let study = v1::StudyDefinition::from(&json);
        let at = |stage: v1::ParticipantStage, block: Option<u32>| {
            let p = v1::Participant {
                stage: stage as i32,
                block,
                order: vec![0, 1],
                ..v1::Participant::default()
            };
            let ids: Vec<String> = view(&p, &study)
                .questionnaire
                .into_iter()
                .map(|i| i.id)
                .collect();
            ids
        };
        assert_eq!(at(v1::ParticipantStage::Questionnaire, Some(0)), ["trust"]);
        assert_eq!(at(v1::ParticipantStage::Questionnaire, Some(1)), ["agent"]);
        assert_eq!(at(v1::ParticipantStage::Questionnaire, None), ["prefer"]);
        assert!(
            at(v1::ParticipantStage::Block, Some(1)).is_empty(),
            "only in its stage"
        );
    }
}
