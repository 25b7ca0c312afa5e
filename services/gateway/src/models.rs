//! The research page's models: every version in the registry, which one of
//! each name is live, and how each job's candidate compared with the live
//! version on the job's own evaluation, so a candidate's numbers are seen
//! before anyone promotes it; and promoting or rolling back, an admin's
//! (as `tandem model promote` and `tandem model rollback`).

use std::collections::BTreeMap;

use axum::extract::rejection::JsonRejection;
use axum::extract::{Path, State};
use axum::{Extension, Json};
use serde::Serialize;
use tandem_proto::v1;
use tandem_serving::auth::{Caller, on_behalf_of};

use crate::Gateway;
use crate::api::ApiError;

/// A model version as the page shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelView {
    /// The name, e.g. `shared`.
    pub name: String,
    /// Its version.
    pub version: u32,
    /// `policy` or `cvae`.
    pub kind: String,
    /// Whether it is `NAME@live`, the version served.
    pub live: bool,
    /// The live version only: the version a rollback makes live (none: a
    /// rollback is refused).
    pub rollback_to: Option<u32>,
    /// Milliseconds since the Unix epoch.
    pub created_ms: i64,
    /// The metrics its manifest records (its training's evaluation).
    pub metrics: BTreeMap<String, f64>,
    /// Its job's gate, for a job's model.
    pub evaluation: Option<v1::Evaluation>,
    /// What happened to it, oldest first (who published, promoted, forced,
    /// rolled it back, or had a promotion refused).
    pub history: Vec<EventView>,
}

/// One entry of a version's history as the page shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventView {
    /// `published`, `promoted`, `forced`, `refused` or `rolled_back`.
    pub kind: String,
    /// Who: a token's name, `PERSON via TOKEN` (the page's logged-in
    /// person, through the gateway's token), `job ID`, or `anonymous
    /// (ADDRESS)`.
    pub by: String,
    /// Milliseconds since the Unix epoch.
    pub at_ms: i64,
    /// The gate's verdict, where one ran.
    pub verdict: Option<String>,
}

impl EventView {
    fn new(e: &v1::VersionEvent) -> Self {
        Self {
            kind: tandem_proto::names::name(e.kind()),
            by: e.by.clone(),
            at_ms: e.at.as_ref().map_or(0, tandem_wire::millis_of_timestamp),
            verdict: e.evaluation.as_ref().map(|g| g.verdict.clone()),
        }
    }
}

impl ModelView {
    fn new(v: &v1::ModelVersion) -> Self {
        let metrics = serde_json::from_str::<serde_json::Value>(&v.manifest_json)
            .ok()
            .and_then(|m| serde_json::from_value(m.get("metrics")?.clone()).ok())
            .unwrap_or_default();
        Self {
            name: v.name.clone(),
            version: v.version,
            kind: v.kind.clone(),
            live: v.live,
            rollback_to: (v.rollback_to > 0).then_some(v.rollback_to),
            created_ms: v
                .created
                .as_ref()
                .map_or(0, tandem_wire::millis_of_timestamp),
            metrics,
            evaluation: v.evaluation.clone(),
            history: v.history.iter().map(EventView::new).collect(),
        }
    }
}

/// `message` as a call made for the page's logged-in `caller` (none without
/// logins), so the version's history names them.
fn for_caller<T>(message: T, caller: Option<&Caller>) -> tonic::Request<T> {
    let mut request = tonic::Request::new(message);
    if let Some(caller) = caller {
        on_behalf_of(&mut request, &caller.name);
    }
    request
}

/// `GET /api/v1/models`: every version, by name, newest first.
pub async fn list_models(
    State(gw): State<Gateway>,
) -> Result<Json<BTreeMap<&'static str, Vec<ModelView>>>, ApiError> {
    let versions = gw
        .registry()?
        .list(v1::ListModelsRequest::default())
        .await?
        .into_inner()
        .versions;
    let mut views: Vec<ModelView> = versions.iter().map(ModelView::new).collect();
    views.sort_by(|a, b| a.name.cmp(&b.name).then(b.version.cmp(&a.version)));
    Ok(Json(BTreeMap::from([("models", views)])))
}

/// What `POST /api/v1/models/{name}/promote` takes.
#[derive(Debug, serde::Deserialize)]
pub struct PromoteBody {
    /// The version to make live.
    pub version: u32,
    /// Past the gate (recorded in the version's history).
    #[serde(default)]
    pub force: bool,
}

/// `POST /api/v1/models/{name}/promote` `{"version", "force"?}`: makes that
/// version `NAME@live` if it passes the gate (or `force`); the version now
/// live. A refusal is a 409 with the gate's verdict.
pub async fn promote(
    State(gw): State<Gateway>,
    caller: Option<Extension<Caller>>,
    Path(name): Path<String>,
    body: Result<Json<PromoteBody>, JsonRejection>,
) -> Result<Json<ModelView>, ApiError> {
    let Json(PromoteBody { version, force }) = body?;
    let request = v1::PromoteRequest {
        name,
        version,
        force,
    };
    let live = gw
        .registry()?
        .promote(for_caller(request, caller.as_deref()))
        .await?
        .into_inner();
    Ok(Json(ModelView::new(&live)))
}

/// `POST /api/v1/models/{name}/rollback`: makes the version live before the
/// current one live again; the version now live.
pub async fn rollback(
    State(gw): State<Gateway>,
    caller: Option<Extension<Caller>>,
    Path(name): Path<String>,
) -> Result<Json<ModelView>, ApiError> {
    let request = v1::RollbackRequest { name };
    let live = gw
        .registry()?
        .rollback(for_caller(request, caller.as_deref()))
        .await?
        .into_inner();
    Ok(Json(ModelView::new(&live)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_version_shows_its_manifest_metrics_and_its_gate() {
        let v = v1::ModelVersion {
            name: "pretrain".into(),
            version: 2,
            kind: "policy".into(),
            manifest_json: r#"{"metrics": {"success_rate": 0.035, "return_ratio": 0.2}}"#.into(),
            live: false,
            evaluation: Some(v1::Evaluation {
                metric: "return_ratio".into(),
                candidate: 0.2,
                live_version: 1,
                live: 0.9,
                promoted: false,
                verdict: "does not beat".into(),
            }),
            history: vec![v1::VersionEvent {
                kind: v1::VersionEventKind::Forced.into(),
                by: "root".into(),
                ..v1::VersionEvent::default()
            }],
            ..v1::ModelVersion::default()
        };
        let view = ModelView::new(&v);
        assert_eq!(view.metrics["success_rate"], 0.035);
        assert_eq!(
            (view.history[0].kind.as_str(), view.history[0].by.as_str()),
            ("forced", "root")
        );
        let gate = view.evaluation.unwrap();
        assert_eq!(
            (gate.live_version, gate.live, gate.promoted),
            (1, 0.9, false)
        );
        let bare = ModelView::new(&v1::ModelVersion {
            manifest_json: "not json".into(),
            ..v
        });
        assert!(bare.metrics.is_empty());
    }
}
