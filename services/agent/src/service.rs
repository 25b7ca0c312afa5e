//! `tandem.v1.Agent`.

use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;

use tandem_models::fused::Tape;
use tandem_proto::action_from_index;
use tandem_proto::v1::agent_server::{Agent, AgentServer};
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::{
    DecideRequest, DecideResponse, InfoRequest, ListModelsRequest, ModelInfo, PrepareRequest,
};
use tandem_registry::{SlotError, fetch, split_label};
use tandem_serving::auth::AuthChannel;
use tandem_serving::{BoxStream, batched, single, standard_routes};
use tokio::net::TcpListener;
use tonic::server::NamedService;
use tonic::{Request, Response, Status, Streaming};

use crate::model::{AgentError, LoadedModel, ModelSlot, info, load};

impl From<AgentError> for Status {
    fn from(e: AgentError) -> Self {
        match e {
            AgentError::Slot(SlotError::Empty) => Status::unavailable(e.to_string()),
            AgentError::Slot(SlotError::NotPrepared(_)) => {
                Status::failed_precondition(e.to_string())
            }
            // The detail names files on this machine: logged, not sent.
            AgentError::Model(m) => {
                tracing::warn!(error = %m, "a model version does not load");
                Status::failed_precondition("the model version does not load as a policy")
            }
        }
    }
}

/// Where `Prepare` fetches versions from.
#[derive(Debug, Clone)]
pub struct RegistrySource {
    /// The registry.
    pub client: ModelRegistryClient<AuthChannel>,
    /// Local cache directory for fetched versions.
    pub cache: PathBuf,
}

/// The gRPC service over a swappable model.
#[derive(Debug, Clone)]
pub struct AgentService {
    slot: Arc<ModelSlot>,
    registry: Option<RegistrySource>,
}

impl AgentService {
    /// Serves whatever `slot` holds; `registry` is where `Prepare` loads
    /// pinned versions from (without one, `Prepare` is UNAVAILABLE).
    pub fn new(slot: Arc<ModelSlot>, registry: Option<RegistrySource>) -> Self {
        Self { slot, registry }
    }

    /// The tonic server for this service.
    pub fn into_server(self) -> AgentServer<Self> {
        AgentServer::new(self)
    }
}

/// Answers a batch whose requests may name different versions: each version's
/// requests are one forward pass; answers keep the requests' order.
fn answer_mixed(
    slot: &ModelSlot,
    requests: &[DecideRequest],
    tape: &mut Tape,
) -> Vec<DecideResponse> {
    if requests
        .iter()
        .all(|r| r.model_version == requests[0].model_version)
    {
        return answer(slot.get_version(&requests[0].model_version), requests, tape);
    }
    let mut out: Vec<Option<DecideResponse>> = vec![None; requests.len()];
    let mut versions: Vec<&str> = requests.iter().map(|r| r.model_version.as_str()).collect();
    versions.sort_unstable();
    versions.dedup();
    for version in versions {
        let (index, group): (Vec<usize>, Vec<DecideRequest>) = requests
            .iter()
            .enumerate()
            .filter(|(_, r)| r.model_version == version)
            .map(|(i, r)| (i, r.clone()))
            .unzip();
        for (i, response) in index
            .into_iter()
            .zip(answer(slot.get_version(version), &group, tape))
        {
            out[i] = Some(response);
        }
    }
    out.into_iter()
        .map(|r| r.unwrap_or_else(|| unreachable!("every request is in one group")))
        .collect()
}

/// Splits `name:version` (or `name`, its live version).
fn parse_version(text: &str) -> Result<(&str, Option<u32>), Status> {
    split_label(text).ok_or_else(|| {
        Status::invalid_argument(format!(
            "model version {text:?}: expected name or name:NUMBER"
        ))
    })
}

/// Answers a batch of requests with one forward pass; requests that cannot
/// be answered get an `error` instead of an action.
fn answer(
    model: Result<Arc<LoadedModel>, SlotError>,
    requests: &[DecideRequest],
    tape: &mut Tape,
) -> Vec<DecideResponse> {
    let failed = |r: &DecideRequest, status: Status| DecideResponse {
        id: r.id,
        error: status.message().to_owned(),
        code: status.code() as i32,
        ..DecideResponse::default()
    };
    let model = match model {
        Ok(model) => model,
        Err(e) => {
            let status = Status::from(AgentError::from(e));
            return requests.iter().map(|r| failed(r, status.clone())).collect();
        }
    };
    let n = model.model.input_len();
    let good: Vec<&DecideRequest> = requests.iter().filter(|r| r.features.len() == n).collect();
    let mut features = Vec::with_capacity(good.len() * n);
    for r in &good {
        features.extend_from_slice(&r.features);
    }
    let mut decisions = if good.is_empty() {
        Vec::new()
    } else {
        metrics::histogram!("tandem_agent_batch_size").record(good.len() as f64);
        metrics::counter!("tandem_agent_decisions_total").increment(good.len() as u64);
        model.model.decide(&features, good.len(), tape)
    }
    .into_iter();
    requests
        .iter()
        .map(|r| {
            if r.features.len() != n {
                return failed(
                    r,
                    Status::invalid_argument(format!(
                        "{} features, the model {} reads {n}",
                        r.features.len(),
                        model.version
                    )),
                );
            }
            let (a, lp) = decisions
                .next()
                .unwrap_or_else(|| unreachable!("one decision per good request"));
            DecideResponse {
                id: r.id,
                action: action_from_index(a as i64).unwrap_or_default() as i32,
                log_probs: lp.to_vec(),
                model_version: model.version.clone(),
                error: String::new(),
                code: 0,
            }
        })
        .collect()
}

#[tonic::async_trait]
impl Agent for AgentService {
    async fn decide(
        &self,
        request: Request<DecideRequest>,
    ) -> Result<Response<DecideResponse>, Status> {
        let request = request.into_inner();
        let model = self
            .slot
            .get_version(&request.model_version)
            .map_err(AgentError::from)?;
        let answers = answer(Ok(model), &[request], &mut Tape::default());
        single(answers, |r| (&r.error, r.code))
    }

    type DecideStreamStream = BoxStream<DecideResponse>;

    async fn decide_stream(
        &self,
        request: Request<Streaming<DecideRequest>>,
    ) -> Result<Response<Self::DecideStreamStream>, Status> {
        let slot = Arc::clone(&self.slot);
        let mut tape = Tape::default();
        let stream = batched(request.into_inner(), move |batch| {
            answer_mixed(&slot, batch, &mut tape)
        });
        Ok(Response::new(stream))
    }

    async fn info(&self, _request: Request<InfoRequest>) -> Result<Response<ModelInfo>, Status> {
        let model = self.slot.get().map_err(AgentError::from)?;
        Ok(Response::new(info(&model)))
    }

    async fn prepare(
        &self,
        request: Request<PrepareRequest>,
    ) -> Result<Response<ModelInfo>, Status> {
        let wanted = request.into_inner().model_version;
        let (name, version) = parse_version(&wanted)?;
        if let Some(v) = version
            && let Ok(model) = self.slot.get_version(&format!("{name}:{v}"))
        {
            return Ok(Response::new(info(&model)));
        }
        let source = self.registry.clone().ok_or_else(|| {
            Status::unavailable("this agent has no registry to load versions from")
        })?;
        let mut client = source.client;
        let listed = client
            .list(ListModelsRequest {
                name: name.to_owned(),
            })
            .await?
            .into_inner()
            .versions;
        let found = match version {
            Some(v) => listed.iter().find(|m| m.version == v),
            None => listed.iter().find(|m| m.live),
        }
        .ok_or_else(|| {
            Status::not_found(format!("the registry has no model version {wanted:?}"))
        })?;
        let label = format!("{}:{}", found.name, found.version);
        if let Ok(model) = self.slot.get_version(&label) {
            return Ok(Response::new(info(&model)));
        }
        let dir = fetch(&mut client, &found.name, found.version, &source.cache).await?;
        let model = tokio::task::spawn_blocking(move || load(&dir, label))
            .await
            .map_err(|e| Status::internal(format!("loading the model: {e}")))??;
        Ok(Response::new(info(&self.slot.pin(model))))
    }
}

/// Serves the agent, with gRPC health and reflection, until `shutdown`.
///
/// # Errors
/// The transport's error if serving fails.
pub async fn serve(
    listener: TcpListener,
    service: AgentService,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), tonic::transport::Error> {
    let mut routes = standard_routes(&[<AgentServer<AgentService> as NamedService>::NAME]).await;
    routes.add_service(service.into_server());
    tandem_serving::serve(listener, routes.routes(), shutdown).await
}
