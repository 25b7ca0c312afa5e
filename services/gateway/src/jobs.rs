//! The research page's training jobs: list, start and cancel them, and
//! follow one's curve as server-sent events from the trainer's `WatchJob`
//! (which replays the curve from the first update, then follows it).

use std::collections::HashMap;
use std::convert::Infallible;

use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures_util::{Stream, StreamExt};
use serde::{Deserialize, Serialize};
use tandem_proto::names::name_of;
use tandem_proto::v1;
use tandem_wire::json_to_struct;

use crate::Gateway;
use crate::api::ApiError;

/// A job as the page shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JobView {
    /// Job id.
    pub id: String,
    /// `pretrain`, `cvae`, `shared` or `eval`.
    pub stage: String,
    /// `queued`, `running`, `succeeded`, `failed` or `cancelled`.
    pub state: String,
    /// Milliseconds since the Unix epoch.
    pub created_ms: i64,
    /// The published version, once succeeded.
    pub model_version: String,
    /// Why it failed.
    pub error: String,
    /// Final metrics.
    pub metrics: HashMap<String, f64>,
}

impl JobView {
    fn new(j: &v1::Job) -> Self {
        Self {
            id: j.id.clone(),
            stage: name_of::<v1::Stage>(j.stage),
            state: name_of::<v1::JobState>(j.state),
            created_ms: j
                .created
                .as_ref()
                .map_or(0, tandem_wire::millis_of_timestamp),
            model_version: j.model_version.clone(),
            error: j.error.clone(),
            metrics: j.metrics.clone(),
        }
    }
}

/// One point of a job's curve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProgressView {
    /// Environment steps (or epochs) so far.
    pub step: u64,
    /// The job's total.
    pub total_steps: u64,
    /// Mean episode reward of the update.
    pub mean_reward: f64,
    /// Sample processing rate.
    pub spr: f64,
    /// Loss of the update.
    pub loss: f64,
    /// Stage III with checkpoints: the mean ΣR1 of the policy played
    /// greedily on held-out layouts after this update (null on updates
    /// without a checkpoint).
    pub checkpoint_r1: Option<f64>,
    /// The job's state.
    pub state: String,
}

impl From<&v1::JobProgress> for ProgressView {
    fn from(p: &v1::JobProgress) -> Self {
        Self {
            step: p.step,
            total_steps: p.total_steps,
            mean_reward: p.mean_reward,
            spr: p.spr,
            loss: p.loss,
            checkpoint_r1: p.checkpoint_r1,
            state: name_of::<v1::JobState>(p.state),
        }
    }
}

/// `GET /api/v1/jobs`: every job the trainer knows, newest first.
pub async fn list_jobs(
    State(gw): State<Gateway>,
) -> Result<Json<HashMap<&'static str, Vec<JobView>>>, ApiError> {
    let jobs = gw
        .trainer()?
        .list_jobs(v1::ListJobsRequest {})
        .await?
        .into_inner()
        .jobs;
    let mut views: Vec<JobView> = jobs.iter().map(JobView::new).collect();
    views.sort_by_key(|j| std::cmp::Reverse(j.created_ms));
    Ok(Json(HashMap::from([("jobs", views)])))
}

/// What the research page asks for.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartJob {
    /// `pretrain`, `cvae`, `shared` or `eval`.
    pub stage: String,
    /// The stage's settings (e.g. `{"steps": 100000}`).
    #[serde(default)]
    pub config: Option<serde_json::Value>,
    /// Stage II: the recorded trials to learn from (default: the trainer's
    /// choice, every recorded manual trial).
    #[serde(default)]
    pub trial_ids: Vec<String>,
    /// Publish under this model name.
    #[serde(default)]
    pub publish_as: String,
    /// The models the job builds on, by role (`pretrain`, `cvae`): a name or
    /// `name:version` (default: the latest of the role's own name).
    #[serde(default)]
    pub inputs: HashMap<String, String>,
}

/// `POST /api/v1/jobs`.
pub async fn start_job(
    State(gw): State<Gateway>,
    body: Result<Json<StartJob>, JsonRejection>,
) -> Result<(StatusCode, Json<JobView>), ApiError> {
    let Json(req) = body?;
    let stage = v1::Stage::from_str_name(&format!("STAGE_{}", req.stage.to_uppercase()))
        .filter(|s| *s != v1::Stage::Unspecified)
        .ok_or_else(|| {
            ApiError::new(
                StatusCode::BAD_REQUEST,
                format!(
                    "unknown stage {:?} (pretrain, cvae, shared, eval)",
                    req.stage
                ),
            )
        })?;
    let config = match req.config {
        None => None,
        Some(v) => Some(json_to_struct(v).ok_or_else(|| {
            ApiError::new(StatusCode::BAD_REQUEST, "config must be a JSON object")
        })?),
    };
    let job = gw
        .trainer()?
        .start_job(v1::StartJobRequest {
            stage: stage as i32,
            config,
            trial_ids: req.trial_ids,
            publish_as: req.publish_as,
            inputs: req.inputs,
        })
        .await?
        .into_inner();
    Ok((StatusCode::CREATED, Json(JobView::new(&job))))
}

/// `POST /api/v1/jobs/{id}/cancel`.
pub async fn cancel_job(
    State(gw): State<Gateway>,
    Path(id): Path<String>,
) -> Result<Json<JobView>, ApiError> {
    let job = gw
        .trainer()?
        .cancel_job(v1::CancelJobRequest { id })
        .await?
        .into_inner();
    Ok(Json(JobView::new(&job)))
}

/// `GET /api/v1/jobs/{id}/progress`: server-sent `progress` events (JSON
/// [`ProgressView`]), one per update from the first, then an `end` event.
pub async fn job_progress(
    State(gw): State<Gateway>,
    Path(id): Path<String>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let stream = gw
        .trainer()?
        .watch_job(v1::WatchJobRequest { id })
        .await?
        .into_inner();
    let events = stream
        .map(|item| {
            let event = match item {
                Ok(p) => Event::default()
                    .event("progress")
                    .json_data(ProgressView::from(&p))
                    .unwrap_or_else(|_| Event::default().event("progress")),
                Err(status) => Event::default().event("failed").data(status.message()),
            };
            Ok(event)
        })
        .chain(futures_util::stream::once(async {
            Ok(Event::default().event("end").data("{}"))
        }));
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_progress_event_carries_the_checkpoint_when_there_is_one() {
        let mut p = v1::JobProgress {
            step: 2048,
            total_steps: 4096,
            mean_reward: 12.5,
            state: v1::JobState::Running as i32,
            ..v1::JobProgress::default()
        };
        let plain = serde_json::to_value(ProgressView::from(&p)).unwrap();
        assert_eq!(plain["checkpoint_r1"], serde_json::Value::Null);
        assert_eq!(plain["state"], "running");
        p.checkpoint_r1 = Some(529.25);
        let view = serde_json::to_value(ProgressView::from(&p)).unwrap();
        assert_eq!(view["checkpoint_r1"], 529.25);
        assert_eq!(view["step"], 2048);
    }
}
