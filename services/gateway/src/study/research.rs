//! The research page's studies, under `/api/v1/studies` (a researcher's,
//! with logins): create one from its JSON definition, make participant
//! links, follow the participants, and download the export as one zip.

use std::collections::HashMap;
use std::io::Write;

use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use tandem_proto::names::from_name;
use tandem_proto::v1;
use tandem_wire::millis_of_timestamp;
use tandem_wire::study::{StudyJson, stage_name};

use crate::Gateway;
use crate::api::ApiError;

/// A study as the page lists it.
#[derive(Debug, Serialize)]
pub struct StudyView {
    /// Its definition.
    pub definition: StudyJson,
    /// When it was created (ms since the epoch).
    pub created_ms: i64,
    /// Participant links made.
    pub participants: u32,
    /// Participants who finished.
    pub finished: u32,
}

fn study_view(s: &v1::Study) -> StudyView {
    StudyView {
        definition: s
            .definition
            .as_ref()
            .map(StudyJson::from)
            .unwrap_or_default(),
        created_ms: s.created.as_ref().map_or(0, millis_of_timestamp),
        participants: s.participants,
        finished: s.finished,
    }
}

/// `GET /api/v1/studies`.
pub async fn list(
    State(gw): State<Gateway>,
) -> Result<Json<HashMap<&'static str, Vec<StudyView>>>, ApiError> {
    let studies = gw
        .studies()
        .list_studies(v1::ListStudiesRequest {})
        .await?
        .into_inner()
        .studies;
    Ok(Json(HashMap::from([(
        "studies",
        studies.iter().map(study_view).collect(),
    )])))
}

/// `POST /api/v1/studies`: the study's JSON definition (as `tandem study
/// create` reads from a file).
pub async fn create(
    State(gw): State<Gateway>,
    body: Result<Json<StudyJson>, JsonRejection>,
) -> Result<(StatusCode, Json<StudyView>), ApiError> {
    let Json(definition) = body?;
    let study = gw
        .studies()
        .create_study(v1::CreateStudyRequest {
            definition: Some(v1::StudyDefinition::from(&definition)),
        })
        .await?
        .into_inner();
    Ok((StatusCode::CREATED, Json(study_view(&study))))
}

/// A participant as the page lists it.
#[derive(Debug, Serialize)]
pub struct ParticipantRow {
    /// The code.
    pub code: String,
    /// What the lobby and the trials' listings call the participant
    /// ([`crate::view::alias`]).
    pub alias: String,
    /// The link's path (`/p/CODE`; the page adds its origin).
    pub link: String,
    /// The stage.
    pub stage: String,
    /// The block due, by index.
    pub block: Option<u32>,
    /// The episode due.
    pub episode: u32,
    /// Trials played.
    pub trials: usize,
    /// Whether the link carried a recruitment id.
    pub recruited: bool,
    /// When they consented (ms since the epoch).
    pub consented_ms: Option<i64>,
    /// When they finished (ms since the epoch).
    pub finished_ms: Option<i64>,
    /// When they withdrew (ms since the epoch).
    pub withdrawn_ms: Option<i64>,
    /// The episode's trial while it runs.
    pub trial_id: Option<String>,
    /// Whether a page of theirs plays that trial now (false: they left it,
    /// or their page dropped, and it waits for them to come back).
    pub connected: Option<bool>,
}

fn participant_row(p: &v1::Participant) -> ParticipantRow {
    ParticipantRow {
        code: p.code.clone(),
        alias: crate::view::alias(&p.code),
        link: format!("/p/{}", p.code),
        stage: stage_name(p.stage),
        block: p.block,
        episode: p.episode,
        trials: p.trial_ids.len(),
        recruited: p.recruited,
        consented_ms: p.consented.as_ref().map(millis_of_timestamp),
        finished_ms: p.finished.as_ref().map(millis_of_timestamp),
        withdrawn_ms: p.withdrawn.as_ref().map(millis_of_timestamp),
        trial_id: Some(p.trial_id.clone()).filter(|t| !t.is_empty()),
        connected: None,
    }
}

/// `GET /api/v1/studies/{name}/participants`: where each participant is,
/// and whether those in a trial are connected to it (the research page's
/// live view polls it).
pub async fn participants(
    State(gw): State<Gateway>,
    Path(name): Path<String>,
) -> Result<Json<HashMap<&'static str, Vec<ParticipantRow>>>, ApiError> {
    let found = gw
        .studies()
        .list_participants(v1::ListParticipantsRequest { study: name })
        .await?
        .into_inner()
        .participants;
    let mut rows: Vec<ParticipantRow> = found.iter().map(participant_row).collect();
    let mut orchestrator = gw.orchestrator();
    for row in &mut rows {
        let Some(id) = &row.trial_id else {
            continue;
        };
        // A trial another orchestrator of the datastore runs is not known
        // here: its connection is not said.
        if let Ok(trial) = orchestrator
            .get_trial(v1::GetTrialRequest { id: id.clone() })
            .await
        {
            let trial = trial.into_inner();
            // A watch block's trial has no human slot to be connected to.
            let played = trial
                .spec
                .as_ref()
                .and_then(|s| s.human.as_ref())
                .is_some_and(|h| matches!(h.kind, Some(v1::human_spec::Kind::Client(_))));
            row.connected = (played && trial.state != v1::TrialState::Ended as i32)
                .then_some(!trial.client.is_empty());
        }
    }
    Ok(Json(HashMap::from([("participants", rows)])))
}

/// How many links to make.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AddBody {
    /// How many.
    pub count: u32,
}

/// `POST /api/v1/studies/{name}/participants`: new participant links.
pub async fn add(
    State(gw): State<Gateway>,
    Path(name): Path<String>,
    body: Result<Json<AddBody>, JsonRejection>,
) -> Result<(StatusCode, Json<HashMap<&'static str, Vec<ParticipantRow>>>), ApiError> {
    let Json(body) = body?;
    let made = gw
        .studies()
        .add_participants(v1::AddParticipantsRequest {
            study: name,
            count: body.count,
        })
        .await?
        .into_inner()
        .participants;
    Ok((
        StatusCode::CREATED,
        Json(HashMap::from([(
            "participants",
            made.iter().map(participant_row).collect(),
        )])),
    ))
}

/// What `POST /api/v1/studies/{name}/delete` deletes besides the study.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeleteBody {
    /// Also the trials its participants played, and their steps.
    #[serde(default)]
    pub trials: bool,
}

/// What a deletion took.
#[derive(Debug, Serialize)]
pub struct Deleted {
    /// Participants deleted.
    pub participants: u32,
    /// Trials deleted.
    pub trials: u32,
}

/// `POST /api/v1/studies/{name}/preview`: a preview participant, to try
/// the study as a participant would with nothing recorded (`201` its row,
/// with the link to open).
pub async fn preview(
    State(gw): State<Gateway>,
    Path(name): Path<String>,
) -> Result<(StatusCode, Json<ParticipantRow>), ApiError> {
    let made = gw
        .studies()
        .preview(v1::PreviewRequest { study: name })
        .await?
        .into_inner();
    Ok((StatusCode::CREATED, Json(participant_row(&made))))
}

/// `POST /api/v1/studies/{name}/delete`: an admin's; 409 while one of its
/// trials runs.
pub async fn delete(
    State(gw): State<Gateway>,
    Path(name): Path<String>,
    body: Result<Json<DeleteBody>, JsonRejection>,
) -> Result<Json<Deleted>, ApiError> {
    let Json(body) = body?;
    let gone = gw
        .studies()
        .delete_study(v1::DeleteStudyRequest {
            study: name,
            trials: body.trials,
        })
        .await?
        .into_inner();
    Ok(Json(Deleted {
        participants: gone.participants,
        trials: gone.trials,
    }))
}

/// The export's format.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExportQuery {
    /// `csv` (default) or `jsonl`.
    #[serde(default)]
    pub format: Option<String>,
}

/// `GET /api/v1/studies/{name}/export?format=csv|jsonl`: every file of the
/// export (as `tandem data export --study` writes them) in one zip.
pub async fn export(
    State(gw): State<Gateway>,
    Path(name): Path<String>,
    Query(query): Query<ExportQuery>,
) -> Result<Response, ApiError> {
    let format = match query.format.as_deref() {
        None => v1::ExportFormat::Csv,
        Some(f) => match from_name::<v1::ExportFormat>(f) {
            v1::ExportFormat::Unspecified => {
                return Err(ApiError::bad_request(format!("format {f:?}: csv or jsonl")));
            }
            known => known,
        },
    };
    let mut stream = gw
        .studies()
        .export_study(v1::ExportStudyRequest {
            study: name.clone(),
            format: format as i32,
        })
        .await?
        .into_inner();
    // Each chunk goes into the zip as it comes: what is held is the
    // compressed archive, not the tables as well.
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let mut current: Option<String> = None;
    while let Some(chunk) = stream.message().await? {
        if current.as_deref() != Some(chunk.file.as_str()) {
            zip.start_file(
                format!("{name}/{}", chunk.file),
                zip::write::FileOptions::default(),
            )
            .map_err(zip_failed)?;
            current = Some(chunk.file);
        }
        zip.write_all(&chunk.data).map_err(zip_failed)?;
    }
    let zipped = zip.finish().map_err(zip_failed)?.into_inner();
    Ok((
        [
            (header::CONTENT_TYPE, "application/zip".to_owned()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{name}.zip\""),
            ),
        ],
        zipped,
    )
        .into_response())
}

/// A failure of the zip writer (into memory: not the caller's fault).
fn zip_failed(e: impl std::fmt::Display) -> ApiError {
    ApiError::new(
        StatusCode::INTERNAL_SERVER_ERROR,
        format!("zipping the export: {e}"),
    )
}
