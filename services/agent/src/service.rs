//! `tandem.v1.Agent`.

use std::future::Future;
use std::sync::Arc;

use tandem_models::fused::Tape;
use tandem_proto::action_from_index;
use tandem_proto::serving::{BoxStream, batched, reflection};
use tandem_proto::v1::agent_server::{Agent, AgentServer};
use tandem_proto::v1::{DecideRequest, DecideResponse, InfoRequest, ModelInfo};
use tokio::net::TcpListener;
use tokio_stream::wrappers::TcpListenerStream;
use tonic::{Request, Response, Status, Streaming};

use crate::model::{AgentError, LoadedModel, ModelSlot};

impl From<AgentError> for Status {
    fn from(e: AgentError) -> Self {
        match e {
            AgentError::NoModel => Status::unavailable(e.to_string()),
            AgentError::Model(m) => Status::failed_precondition(m.to_string()),
        }
    }
}

/// The gRPC service over a swappable model.
#[derive(Debug, Clone)]
pub struct AgentService {
    slot: Arc<ModelSlot>,
}

impl AgentService {
    /// Serves whatever `slot` holds.
    pub fn new(slot: Arc<ModelSlot>) -> Self {
        Self { slot }
    }
}

/// Answers a batch of requests with one forward pass; requests that cannot
/// be answered get an `error` instead of an action.
fn answer(
    model: Result<Arc<LoadedModel>, AgentError>,
    requests: &[DecideRequest],
    tape: &mut Tape,
) -> Vec<DecideResponse> {
    let failed = |r: &DecideRequest, error: String| DecideResponse {
        id: r.id,
        error,
        ..DecideResponse::default()
    };
    let model = match model {
        Ok(model) => model,
        Err(e) => return requests.iter().map(|r| failed(r, e.to_string())).collect(),
    };
    let n = model.input_len();
    let good: Vec<&DecideRequest> = requests.iter().filter(|r| r.features.len() == n).collect();
    let mut features = Vec::with_capacity(good.len() * n);
    for r in &good {
        features.extend_from_slice(&r.features);
    }
    let mut decisions = if good.is_empty() {
        Vec::new()
    } else {
        model.decide(&features, good.len(), tape)
    }
    .into_iter();
    requests
        .iter()
        .map(|r| {
            if r.features.len() != n {
                return failed(
                    r,
                    format!(
                        "{} features, the model {} reads {n}",
                        r.features.len(),
                        model.version
                    ),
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
        let model = self.slot.get()?;
        let mut tape = Tape::default();
        let mut answers = answer(Ok(model), &[request.into_inner()], &mut tape);
        let response = answers
            .pop()
            .unwrap_or_else(|| unreachable!("one answer per request"));
        if response.error.is_empty() {
            Ok(Response::new(response))
        } else {
            Err(Status::invalid_argument(response.error))
        }
    }

    type DecideStreamStream = BoxStream<DecideResponse>;

    async fn decide_stream(
        &self,
        request: Request<Streaming<DecideRequest>>,
    ) -> Result<Response<Self::DecideStreamStream>, Status> {
        let slot = Arc::clone(&self.slot);
        let mut tape = Tape::default();
        let stream = batched(request.into_inner(), move |batch| {
            answer(slot.get(), batch, &mut tape)
        });
        Ok(Response::new(stream))
    }

    async fn info(&self, _request: Request<InfoRequest>) -> Result<Response<ModelInfo>, Status> {
        Ok(Response::new(self.slot.get()?.info()))
    }
}

/// Serves the agent, with gRPC health and reflection, until `shutdown`.
///
/// # Errors
/// The transport's error if serving fails.
pub async fn serve(
    listener: TcpListener,
    slot: Arc<ModelSlot>,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), tonic::transport::Error> {
    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<AgentServer<AgentService>>().await;
    tonic::transport::Server::builder()
        .add_service(health_service)
        .add_service(reflection())
        .add_service(AgentServer::new(AgentService::new(slot)))
        .serve_with_incoming_shutdown(TcpListenerStream::new(listener), shutdown)
        .await
}
