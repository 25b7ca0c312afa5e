//! A stand-in orchestrator for the gateway's own tests: the real
//! `tandem.v1.Orchestrator` service trait, served over gRPC on a loopback
//! port, answering from what a test scripts and keeping what it was asked.
//! The gateway talks to it through its ordinary client, so a test checks
//! the JSON API and the play session against the orchestrator's wire
//! contract without the platform behind it.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError};

use tandem_env::GridConfig;
use tandem_proto::v1::orchestrator_server::{Orchestrator, OrchestratorServer};
use tandem_proto::v1::{self, JoinTrialRequest, JoinTrialResponse};
use tandem_serving::BoxStream;
use tandem_serving::auth::{AuthChannel, Bearer, authed};
use tandem_wire::grid_to_wire;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::{Endpoint, Server};
use tonic::{Request, Response, Status, Streaming};

/// One `JoinTrial` the gateway opened: its frames, and where the test's
/// answers go.
pub(crate) struct Joined {
    /// What the gateway sends (the join first).
    pub frames: Streaming<JoinTrialRequest>,
    /// What the orchestrator answers.
    pub answers: mpsc::Sender<Result<JoinTrialResponse, Status>>,
}

#[derive(Default)]
struct State {
    /// Every `StartTrial` spec, in order.
    started: Vec<v1::TrialSpec>,
    /// The trials it knows, by id.
    trials: HashMap<String, v1::Trial>,
    /// The refusal of the next `StartTrial`, if any.
    refuse: Option<Status>,
}

/// The stand-in's handle for a test.
#[derive(Clone)]
pub(crate) struct Fake {
    state: Arc<Mutex<State>>,
    joins: Arc<tokio::sync::Mutex<mpsc::UnboundedReceiver<Joined>>>,
}

/// The service itself.
struct Service {
    state: Arc<Mutex<State>>,
    joins: mpsc::UnboundedSender<Joined>,
}

fn lock(state: &Mutex<State>) -> std::sync::MutexGuard<'_, State> {
    state.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Fake {
    /// Serves a stand-in on a loopback port: it and a channel to it.
    pub async fn start() -> (Self, AuthChannel) {
        let state = Arc::new(Mutex::new(State::default()));
        let (joins, joined) = mpsc::unbounded_channel();
        let service = Service {
            state: Arc::clone(&state),
            joins,
        };
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        tokio::spawn(
            Server::builder()
                .add_service(OrchestratorServer::new(service))
                .serve_with_incoming(tonic::transport::server::TcpIncoming::from(listener)),
        );
        let channel = Endpoint::from_shared(format!("http://{addr}"))
            .unwrap()
            .connect_lazy();
        let fake = Self {
            state,
            joins: Arc::new(tokio::sync::Mutex::new(joined)),
        };
        (fake, authed(channel, Bearer::default()))
    }

    /// The specs of every trial the gateway asked to start.
    pub fn started(&self) -> Vec<v1::TrialSpec> {
        lock(&self.state).started.clone()
    }

    /// Refuses the next `StartTrial` with `status`.
    pub fn refuse_next_start(&self, status: Status) {
        lock(&self.state).refuse = Some(status);
    }

    /// A trial the stand-in runs, as if started with `spec`.
    pub fn insert(&self, spec: v1::TrialSpec) -> v1::Trial {
        let mut state = lock(&self.state);
        let trial = trial_of(format!("fake-{}", state.trials.len() + 1), spec);
        state.trials.insert(trial.id.clone(), trial.clone());
        trial
    }

    /// The next `JoinTrial` the gateway opens.
    pub async fn next_join(&self) -> Joined {
        self.joins.lock().await.recv().await.expect("a JoinTrial")
    }
}

/// The trial `spec` starts as, with id `id`: waiting for its human, on the
/// default grid with two trees in its last cell.
fn trial_of(id: String, spec: v1::TrialSpec) -> v1::Trial {
    let grid = GridConfig::default();
    let mut trees = vec![0; grid.cells()];
    trees[grid.cells() - 1] = 2;
    v1::Trial {
        id,
        spec: Some(v1::TrialSpec {
            grid: Some(grid_to_wire(&grid)),
            ..spec
        }),
        state: v1::TrialState::WaitingForHuman as i32,
        layout: Some(v1::Layout { trees }),
        ..v1::Trial::default()
    }
}

#[tonic::async_trait]
impl Orchestrator for Service {
    async fn start_trial(
        &self,
        request: Request<v1::StartTrialRequest>,
    ) -> Result<Response<v1::Trial>, Status> {
        let spec = request.into_inner().spec.unwrap_or_default();
        let mut state = lock(&self.state);
        state.started.push(spec.clone());
        if let Some(refusal) = state.refuse.take() {
            return Err(refusal);
        }
        let trial = trial_of(format!("fake-{}", state.started.len()), spec);
        state.trials.insert(trial.id.clone(), trial.clone());
        Ok(Response::new(trial))
    }

    async fn get_trial(
        &self,
        request: Request<v1::GetTrialRequest>,
    ) -> Result<Response<v1::Trial>, Status> {
        let id = request.into_inner().id;
        lock(&self.state)
            .trials
            .get(&id)
            .cloned()
            .map(Response::new)
            .ok_or_else(|| Status::not_found(format!("no trial {id:?}")))
    }

    async fn list_trials(
        &self,
        _: Request<v1::ListTrialsRequest>,
    ) -> Result<Response<v1::ListTrialsResponse>, Status> {
        let trials = lock(&self.state).trials.values().cloned().collect();
        Ok(Response::new(v1::ListTrialsResponse {
            trials,
            ..v1::ListTrialsResponse::default()
        }))
    }

    type WatchTrialStream = BoxStream<v1::TrialEvent>;

    async fn watch_trial(
        &self,
        _: Request<v1::WatchTrialRequest>,
    ) -> Result<Response<Self::WatchTrialStream>, Status> {
        Err(Status::unimplemented("the stand-in is not watched"))
    }

    async fn terminate_trial(
        &self,
        request: Request<v1::TerminateTrialRequest>,
    ) -> Result<Response<v1::Trial>, Status> {
        let id = request.into_inner().id;
        let mut state = lock(&self.state);
        let trial = state
            .trials
            .get_mut(&id)
            .ok_or_else(|| Status::not_found(format!("no trial {id:?}")))?;
        trial.state = v1::TrialState::Ended as i32;
        trial.outcome = v1::TrialOutcome::Terminated as i32;
        Ok(Response::new(trial.clone()))
    }

    type JoinTrialStream = BoxStream<JoinTrialResponse>;

    async fn join_trial(
        &self,
        request: Request<Streaming<JoinTrialRequest>>,
    ) -> Result<Response<Self::JoinTrialStream>, Status> {
        let (answers, rx) = mpsc::channel(16);
        let joined = Joined {
            frames: request.into_inner(),
            answers,
        };
        self.joins
            .send(joined)
            .map_err(|_| Status::unavailable("the test is over"))?;
        Ok(Response::new(Box::pin(ReceiverStream::new(rx))))
    }
}

/// A `JoinTrial` answer carrying `kind`.
pub(crate) fn answer(kind: v1::join_trial_response::Kind) -> Result<JoinTrialResponse, Status> {
    Ok(JoinTrialResponse { kind: Some(kind) })
}
