//! `tandem.v1.Orchestrator`.

mod streams;

use std::sync::Arc;

use tandem_datastore::TrialRow;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::orchestrator_server::{Orchestrator, OrchestratorServer};
use tandem_proto::v1::{
    self, GetTrialRequest, JoinTrialRequest, JoinTrialResponse, ListTrialsRequest,
    ListTrialsResponse, StartTrialRequest, TerminateTrialRequest, Trial, TrialEvent,
    WatchTrialRequest, join_trial_request,
};
use tandem_serving::BoxStream;
use tandem_serving::auth::{Caller, may_join};
use tandem_serving::limits::page;
use tandem_wire::{metrics_to_wire, timestamp_from_micros};
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::Channel;
use tonic::{Request, Response, Status, Streaming};

use crate::HumanConfig;
use crate::limits;
use crate::replicas::{Credentials, Replicas, credentials, forward};
use crate::status::join_refused;
use crate::trial::ClientEvent;

use crate::trials::Trials;
use streams::{relay, send_stored, watch_live};

/// Frames buffered per watcher or client.
const STREAM_BUFFER: usize = 256;

/// The gRPC service over [`Trials`].
#[derive(Debug, Clone)]
pub struct OrchestratorService {
    trials: Arc<Trials>,
    replicas: Option<Arc<Replicas>>,
}

impl OrchestratorService {
    /// Serves `trials`.
    pub fn new(trials: Arc<Trials>) -> Self {
        Self {
            trials,
            replicas: None,
        }
    }

    /// The same, one of several orchestrators on one datastore: calls about
    /// the others' trials are forwarded to them.
    #[must_use]
    pub fn with_replicas(mut self, replicas: Arc<Replicas>) -> Self {
        self.replicas = Some(replicas);
        self
    }

    /// The live orchestrator that owns trial `id`, if another one does and
    /// the call was not forwarded already.
    async fn owner_of(
        &self,
        id: &str,
        forwarded: bool,
    ) -> Result<Option<OrchestratorClient<Channel>>, Status> {
        match &self.replicas {
            Some(replicas) if !forwarded => Ok(replicas.owner_of(id).await?),
            _ => Ok(None),
        }
    }

    /// Every trial of the other live orchestrators in state `state`.
    async fn others_trials(
        &self,
        credentials: &Credentials,
        state: i32,
    ) -> Result<Vec<Trial>, Status> {
        let Some(replicas) = &self.replicas else {
            return Ok(Vec::new());
        };
        let mut all = Vec::new();
        for mut other in replicas.others().await? {
            let mut page_token = String::new();
            loop {
                let page = other
                    .list_trials(forward(
                        credentials.clone(),
                        ListTrialsRequest {
                            state,
                            page_size: 0,
                            page_token,
                        },
                    ))
                    .await?
                    .into_inner();
                all.extend(page.trials);
                if page.next_page_token.is_empty() {
                    break;
                }
                page_token = page.next_page_token;
            }
        }
        Ok(all)
    }

    /// The tonic server for this service.
    pub fn into_server(self) -> OrchestratorServer<Self> {
        OrchestratorServer::new(self)
    }

    /// A trial no longer in memory, from the datastore.
    async fn recorded(&self, id: &str) -> Result<(Trial, TrialRow), Status> {
        let unknown = || Status::not_found(format!("no trial {id:?}"));
        let store = self.trials.datastore().ok_or_else(unknown)?;
        let row = store.trial(id).await.map_err(|_| unknown())?;
        Ok((trial_from_row(&row), row))
    }
}

/// The wire form of a recorded trial. Trials an orchestrator left open are
/// marked INTERRUPTED when the next one starts; until then such a row is
/// reported ENDED with no outcome.
pub fn trial_from_row(row: &TrialRow) -> Trial {
    let config: Option<crate::config::TrialConfig> = serde_json::from_str(&row.spec_json).ok();
    Trial {
        id: row.id.clone(),
        spec: config.as_ref().map(crate::config::TrialConfig::to_proto),
        state: v1::TrialState::Ended as i32,
        outcome: row.outcome.unwrap_or_default() as i32,
        layout: Some(v1::Layout {
            trees: row.layout.iter().map(|&t| u32::from(t)).collect(),
        }),
        steps: row.metrics.map_or(0, |m| m.steps),
        metrics: row.metrics.as_ref().map(metrics_to_wire),
        created: Some(timestamp_from_micros(row.started_us)),
        ended: row.ended_us.map(timestamp_from_micros),
        agent_version: row.agent_version.clone(),
        seed: config.map_or(0, |c| c.seed),
        error: row.error.clone().unwrap_or_default(),
        client: String::new(),
    }
}

#[tonic::async_trait]
impl Orchestrator for OrchestratorService {
    async fn start_trial(
        &self,
        request: Request<StartTrialRequest>,
    ) -> Result<Response<Trial>, Status> {
        let spec = request
            .into_inner()
            .spec
            .ok_or_else(|| Status::invalid_argument("StartTrialRequest.spec is missing"))?;
        let handle = self.trials.start(&spec).await?;
        Ok(Response::new(handle.to_proto()))
    }

    async fn get_trial(
        &self,
        request: Request<GetTrialRequest>,
    ) -> Result<Response<Trial>, Status> {
        let (credentials, forwarded) = credentials(&request);
        let id = request.into_inner().id;
        limits::name("the trial id", &id)?;
        if let Some(handle) = self.trials.get(&id) {
            return Ok(Response::new(handle.to_proto()));
        }
        if let Some(mut owner) = self.owner_of(&id, forwarded).await? {
            match owner
                .get_trial(forward(credentials, GetTrialRequest { id: id.clone() }))
                .await
            {
                // Its owner just stopped, and its lease still holds: the
                // datastore's record until the others mark it.
                Err(status) if status.code() == tonic::Code::Unavailable => {}
                answer => return answer,
            }
        }
        Ok(Response::new(self.recorded(&id).await?.0))
    }

    async fn list_trials(
        &self,
        request: Request<ListTrialsRequest>,
    ) -> Result<Response<ListTrialsResponse>, Status> {
        let (credentials, forwarded) = credentials(&request);
        let r = request.into_inner();
        let wanted = v1::TrialState::try_from(r.state).map_err(|_| {
            Status::invalid_argument(format!("state {} is not a trial state", r.state))
        })?;
        let (offset, size) = page(&r.page_token, r.page_size)?;
        let mut all: Vec<Trial> = self
            .trials
            .list()
            .into_iter()
            .filter(|t| wanted == v1::TrialState::Unspecified || t.state() == wanted)
            .map(|t| t.to_proto())
            .collect();
        if !forwarded {
            let others = self.others_trials(&credentials, r.state).await?;
            if !others.is_empty() {
                all.extend(others);
                // Newest first, as each orchestrator lists its own.
                let created = |t: &Trial| t.created.map_or((0, 0), |c| (c.seconds, c.nanos));
                all.sort_by(|a, b| created(b).cmp(&created(a)).then(b.id.cmp(&a.id)));
            }
        }
        let matching: Vec<Trial> = all.into_iter().skip(offset).take(size + 1).collect();
        let more = matching.len() > size;
        let trials: Vec<Trial> = matching.into_iter().take(size).collect();
        Ok(Response::new(ListTrialsResponse {
            next_page_token: if more {
                (offset + size).to_string()
            } else {
                String::new()
            },
            trials,
        }))
    }

    type WatchTrialStream = BoxStream<TrialEvent>;

    async fn watch_trial(
        &self,
        request: Request<WatchTrialRequest>,
    ) -> Result<Response<Self::WatchTrialStream>, Status> {
        let (credentials, forwarded) = credentials(&request);
        let id = request.into_inner().id;
        limits::name("the trial id", &id)?;
        if self.trials.get(&id).is_none()
            && let Some(mut owner) = self.owner_of(&id, forwarded).await?
        {
            let events = owner
                .watch_trial(forward(credentials, WatchTrialRequest { id }))
                .await?
                .into_inner();
            return Ok(Response::new(Box::pin(events)));
        }
        let (tx, rx) = mpsc::channel(STREAM_BUFFER);
        let store = self.trials.datastore().cloned();
        match self.trials.get(&id) {
            Some(handle) => {
                tokio::spawn(watch_live(handle, store, tx));
            }
            None => {
                let (trial, _) = self.recorded(&id).await?;
                let store = store.ok_or_else(|| Status::not_found(format!("no trial {id:?}")))?;
                let steps = Ok(store.steps(&id, 0).await?);
                tokio::spawn(async move { send_stored(&tx, 0, steps, trial).await });
            }
        }
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }

    async fn terminate_trial(
        &self,
        request: Request<TerminateTrialRequest>,
    ) -> Result<Response<Trial>, Status> {
        let (credentials, forwarded) = credentials(&request);
        let id = request.into_inner().id;
        limits::name("the trial id", &id)?;
        let handle = match self.trials.get(&id) {
            Some(handle) => handle,
            None => {
                if let Some(mut owner) = self.owner_of(&id, forwarded).await? {
                    return owner
                        .terminate_trial(forward(credentials, TerminateTrialRequest { id }))
                        .await;
                }
                return Ok(Response::new(self.recorded(&id).await?.0));
            }
        };
        handle.terminate();
        let mut changed = handle.subscribe();
        while !handle.ended() {
            if changed.changed().await.is_err() {
                break;
            }
        }
        Ok(Response::new(handle.to_proto()))
    }

    type JoinTrialStream = BoxStream<JoinTrialResponse>;

    async fn join_trial(
        &self,
        request: Request<Streaming<JoinTrialRequest>>,
    ) -> Result<Response<Self::JoinTrialStream>, Status> {
        // Set by the server's guard when calls need a token.
        let caller = request.extensions().get::<Caller>().cloned();
        let (credentials, forwarded) = credentials(&request);
        let mut incoming = request.into_inner();
        let join = match incoming.next().await {
            Some(Ok(JoinTrialRequest {
                kind: Some(join_trial_request::Kind::Join(join)),
            })) => join,
            Some(Err(status)) => return Err(status),
            _ => {
                return Err(Status::invalid_argument(
                    "the first JoinTrial frame must be `join`",
                ));
            }
        };
        limits::name("the trial id", &join.trial_id)?;
        if self.trials.get(&join.trial_id).is_none()
            && let Some(mut owner) = self.owner_of(&join.trial_id, forwarded).await?
        {
            // The owner's session, frame for frame: the join, then the
            // caller's frames until its stream ends.
            let first = JoinTrialRequest {
                kind: Some(join_trial_request::Kind::Join(join)),
            };
            let frames = tokio_stream::once(first).chain(incoming.map_while(Result::ok));
            let answers = owner
                .join_trial(forward(credentials, frames))
                .await?
                .into_inner();
            return Ok(Response::new(Box::pin(answers)));
        }
        let handle = self
            .trials
            .get(&join.trial_id)
            .ok_or_else(|| Status::not_found(format!("no running trial {:?}", join.trial_id)))?;
        if let HumanConfig::Client { name } = &handle.config.human {
            may_join(caller.as_ref(), name)?;
        }
        let session = self.trials.session();
        let events = handle
            .claim(session)
            .map_err(|refused| join_refused(refused, &handle.id))?;
        let (frames, rx) = mpsc::channel(STREAM_BUFFER);
        let errors = frames.clone();
        if events
            .send(ClientEvent::Joined {
                session,
                name: join.name,
                frames,
            })
            .await
            .is_err()
        {
            handle.release(session);
            return Err(Status::failed_precondition(format!(
                "trial {} has ended",
                handle.id
            )));
        }
        tracing::info!(trial = %handle.id, session, "client joined");
        tokio::spawn(relay(incoming, events, errors, handle, session));
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }
}
