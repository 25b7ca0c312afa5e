//! `tandem.v1.Datastore`: recorded trials for researchers and trainers.

use std::collections::BTreeMap;
use std::time::Duration;

use serde::Deserialize;
use tandem_env::AssistConfig;
use tandem_proto::v1::datastore_server::{Datastore as DatastoreApi, DatastoreServer};
use tandem_proto::v1::{
    DeleteTrialsRequest, DeleteTrialsResponse, ListRecordedTrialsRequest,
    ListRecordedTrialsResponse, RecordedTrial, RetrieveSamplesRequest, Step, TrialKind,
};
use tandem_serving::BoxStream;
use tandem_serving::limits;
use tandem_wire::{metrics_to_wire, micros_of_timestamp, timestamp_from_micros};
use tokio::sync::{mpsc, watch};
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};

use crate::records::{TrialFilter, TrialRow};
use crate::store::Datastore;
use crate::wire::step_to_wire;

/// How often a follower looks for new steps when no commit wakes it (the
/// writer runs in another process).
const POLL: Duration = Duration::from_millis(200);

/// The gRPC service over a [`Datastore`].
#[derive(Debug, Clone)]
pub struct DatastoreService {
    store: Datastore,
    commits: Option<watch::Receiver<u64>>,
}

impl DatastoreService {
    /// Serves `store`; `commits` (from the in-process writer) wakes
    /// followers of running trials at once instead of at the next poll.
    pub fn new(store: Datastore, commits: Option<watch::Receiver<u64>>) -> Self {
        Self { store, commits }
    }

    /// The tonic server for this service.
    pub fn into_server(self) -> DatastoreServer<Self> {
        DatastoreServer::new(self)
    }
}

/// What a recorded trial's listing shows of its stored spec (the
/// orchestrator's trial configuration as JSON: these fields of it, by the
/// names it stores them under; the orchestrator's tests hold the two
/// together).
#[derive(Debug, Deserialize)]
struct StoredSpec {
    seed: u64,
    assist: AssistConfig,
    human_timeout_ms: u64,
    labels: BTreeMap<String, String>,
    #[serde(default)]
    time_scale: f64,
}

/// The wire form of a recorded trial.
pub fn recorded_trial(row: &TrialRow) -> RecordedTrial {
    let config = serde_json::from_str::<StoredSpec>(&row.spec_json).ok();
    let conditions = config.as_ref().map(|c| tandem_proto::v1::TrialConditions {
        seed: c.seed,
        c1: c.assist.c1,
        c2: c.assist.c2,
        override_probability: c.assist.override_p.unwrap_or(0.0),
        human_timeout_ms: c.human_timeout_ms,
        tick_ms: c
            .labels
            .get(tandem_wire::trial::TICK_LABEL)
            .and_then(|t| t.parse().ok())
            .unwrap_or(0),
        time_scale: c.time_scale,
    });
    let labels = config
        .map(|c| c.labels.into_iter().collect())
        .unwrap_or_default();
    RecordedTrial {
        id: row.id.clone(),
        kind: row.kind as i32,
        human: row.human.clone(),
        agent_version: row.agent_version.clone(),
        steps: row.metrics.map_or(0, |m| m.steps),
        ended: row.ended_us.is_some(),
        metrics: row.metrics.as_ref().map(metrics_to_wire),
        started: Some(timestamp_from_micros(row.started_us)),
        labels,
        conditions,
    }
}

fn non_empty(s: String) -> Option<String> {
    (!s.is_empty()).then_some(s)
}

#[tonic::async_trait]
impl DatastoreApi for DatastoreService {
    async fn list_trials(
        &self,
        request: Request<ListRecordedTrialsRequest>,
    ) -> Result<Response<ListRecordedTrialsResponse>, Status> {
        let r = request.into_inner();
        let kind = TrialKind::try_from(r.kind).map_err(|_| {
            Status::invalid_argument(format!("kind {} is not a trial kind", r.kind))
        })?;
        let (offset, size) = limits::page(&r.page_token, r.page_size)?;
        let filter = TrialFilter {
            started_after_us: r.started_after.as_ref().map(micros_of_timestamp),
            started_before_us: r.started_before.as_ref().map(micros_of_timestamp),
            kind: Some(kind).filter(|&k| k != TrialKind::Unspecified),
            human: non_empty(limits::name("human", &r.human)?.to_owned()),
            agent_version: non_empty(limits::name("agent_version", &r.agent_version)?.to_owned()),
            limit: Some((offset + size + 1).try_into().unwrap_or(u32::MAX)),
        };
        let rows = self.store.list_trials(&filter).await?;
        let page: Vec<RecordedTrial> = rows
            .iter()
            .skip(offset)
            .take(size)
            .map(recorded_trial)
            .collect();
        let more = rows.len() > offset + size;
        Ok(Response::new(ListRecordedTrialsResponse {
            trials: page,
            next_page_token: if more {
                (offset + size).to_string()
            } else {
                String::new()
            },
        }))
    }

    type RetrieveSamplesStream = BoxStream<Step>;

    async fn retrieve_samples(
        &self,
        request: Request<RetrieveSamplesRequest>,
    ) -> Result<Response<Self::RetrieveSamplesStream>, Status> {
        let r = request.into_inner();
        if r.trial_ids.is_empty() {
            return Err(Status::invalid_argument("trial_ids is empty"));
        }
        limits::ids("trial_ids", &r.trial_ids)?;
        for id in &r.trial_ids {
            self.store.trial(id).await?;
        }
        let (tx, rx) = mpsc::channel(1024);
        let store = self.store.clone();
        let mut commits = self.commits.clone();
        tokio::spawn(async move {
            for id in r.trial_ids {
                let mut next = 0u32;
                loop {
                    let ended = match store.trial(&id).await {
                        Ok(t) => t.ended_us.is_some(),
                        Err(e) => {
                            let _ = tx.send(Err(Status::from(e))).await;
                            return;
                        }
                    };
                    let steps = match store.steps(&id, next).await {
                        Ok(steps) => steps,
                        Err(e) => {
                            let _ = tx.send(Err(Status::from(e))).await;
                            return;
                        }
                    };
                    for step in &steps {
                        next = step.step + 1;
                        if tx.send(Ok(step_to_wire(step))).await.is_err() {
                            return;
                        }
                    }
                    // Read `ended` before the steps: a trial seen ended has
                    // had all its steps read.
                    if ended || !r.follow {
                        break;
                    }
                    match &mut commits {
                        Some(c) => {
                            let _ = tokio::time::timeout(POLL, c.changed()).await;
                        }
                        None => tokio::time::sleep(POLL).await,
                    }
                }
            }
        });
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn delete_trials(
        &self,
        request: Request<DeleteTrialsRequest>,
    ) -> Result<Response<DeleteTrialsResponse>, Status> {
        let ids = request.into_inner().trial_ids;
        limits::ids("trial_ids", &ids)?;
        let deleted = self.store.delete_trials(&ids).await?;
        Ok(Response::new(DeleteTrialsResponse {
            deleted: deleted as u32,
        }))
    }
}
