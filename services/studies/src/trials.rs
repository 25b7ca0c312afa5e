//! What a study needs of trials, and nothing more: to start an episode's
//! trial, to see how one stands, to stop one. Two implementations:
//!
//! - [`Local`]: this process's orchestrator ([`tandem_orchestrator::Trials`]);
//!   a trial another replica on its datastore runs is asked of that replica,
//!   with the study caller's credentials, as the orchestrator's own service
//!   forwards a call;
//! - [`Remote`]: an Orchestrator over gRPC, which does the same itself.
//!
//! Either way a trial running on another replica comes back whole rather
//! than as a bare id.

use std::fmt::Debug;
use std::sync::Arc;

use futures_util::future::BoxFuture;
use tandem_orchestrator::{Credentials, Replicas, Trials, forward};
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::{self, GetTrialRequest, StartTrialRequest, TerminateTrialRequest};
use tandem_serving::auth::AuthChannel;
use tonic::Status;
use tonic::transport::Channel;

/// The trials a study's participants play.
pub trait StudyTrials: Debug + Send + Sync + 'static {
    /// Starts a trial of `spec`.
    ///
    /// # Errors
    /// The orchestrator's refusal (a spec it cannot run, no agent, …).
    fn start(&self, spec: v1::TrialSpec) -> BoxFuture<'_, Result<v1::Trial, Status>>;

    /// Trial `id` as it stands; `None` when this source does not know it
    /// (not started yet, or ended and forgotten: the datastore's record is
    /// then what counts).
    ///
    /// # Errors
    /// The orchestrator's failure, other than not knowing the trial.
    fn get<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<Option<v1::Trial>, Status>>;

    /// Ends trial `id` (terminated) if it runs.
    ///
    /// # Errors
    /// The orchestrator's failure.
    fn terminate<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<(), Status>>;

    /// These trials as seen by a caller with `credentials` (the
    /// `authorization` of the study call): what is asked of another replica
    /// is asked with them.
    fn for_caller(&self, credentials: Credentials) -> Arc<dyn StudyTrials>;
}

/// The trials of this process's orchestrator, and through its replicas
/// those the others on its datastore run.
#[derive(Debug, Clone)]
pub struct Local {
    trials: Arc<Trials>,
    replicas: Option<Arc<Replicas>>,
    credentials: Credentials,
}

impl Local {
    /// This process's `trials`, alone on their datastore.
    pub fn new(trials: Arc<Trials>) -> Self {
        Self {
            trials,
            replicas: None,
            credentials: None,
        }
    }

    /// With the other orchestrators on the datastore, asked for the trials
    /// they run.
    #[must_use]
    pub fn with_replicas(self, replicas: Option<Arc<Replicas>>) -> Self {
        Self { replicas, ..self }
    }

    /// The orchestrator that runs trial `id`, if another live one does.
    async fn owner(&self, id: &str) -> Result<Option<OrchestratorClient<Channel>>, Status> {
        match &self.replicas {
            Some(replicas) => Ok(replicas.owner_of(id).await?),
            None => Ok(None),
        }
    }
}

impl StudyTrials for Local {
    fn start(&self, spec: v1::TrialSpec) -> BoxFuture<'_, Result<v1::Trial, Status>> {
        Box::pin(async move { Ok(self.trials.start(&spec).await?.to_proto()) })
    }

    fn get<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<Option<v1::Trial>, Status>> {
        Box::pin(async move {
            if let Some(handle) = self.trials.get(id) {
                return Ok(Some(handle.to_proto()));
            }
            let Some(mut owner) = self.owner(id).await? else {
                return Ok(None);
            };
            let request = forward(
                self.credentials.clone(),
                GetTrialRequest { id: id.to_owned() },
            );
            known(owner.get_trial(request).await)
        })
    }

    fn terminate<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<(), Status>> {
        Box::pin(async move {
            if let Some(handle) = self.trials.get(id) {
                handle.terminate();
            } else if let Some(mut owner) = self.owner(id).await? {
                let request = TerminateTrialRequest { id: id.to_owned() };
                let request = forward(self.credentials.clone(), request);
                known(owner.terminate_trial(request).await)?;
            }
            Ok(())
        })
    }

    fn for_caller(&self, credentials: Credentials) -> Arc<dyn StudyTrials> {
        Arc::new(Self {
            credentials,
            ..self.clone()
        })
    }
}

/// An orchestrator's answer about a trial: the trial, or `None` when it does
/// not know it.
fn known(answer: Result<tonic::Response<v1::Trial>, Status>) -> Result<Option<v1::Trial>, Status> {
    match answer {
        Ok(trial) => Ok(Some(trial.into_inner())),
        Err(status) if status.code() == tonic::Code::NotFound => Ok(None),
        Err(status) => Err(status),
    }
}

/// The trials of an Orchestrator reached over gRPC.
#[derive(Debug, Clone)]
pub struct Remote(pub OrchestratorClient<AuthChannel>);

impl StudyTrials for Remote {
    fn start(&self, spec: v1::TrialSpec) -> BoxFuture<'_, Result<v1::Trial, Status>> {
        let mut client = self.0.clone();
        Box::pin(async move {
            let request = StartTrialRequest { spec: Some(spec) };
            Ok(client.start_trial(request).await?.into_inner())
        })
    }

    fn get<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<Option<v1::Trial>, Status>> {
        let mut client = self.0.clone();
        Box::pin(async move {
            let request = GetTrialRequest { id: id.to_owned() };
            known(client.get_trial(request).await)
        })
    }

    fn terminate<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<(), Status>> {
        let mut client = self.0.clone();
        Box::pin(async move {
            let request = TerminateTrialRequest { id: id.to_owned() };
            known(client.terminate_trial(request).await).map(|_| ())
        })
    }

    fn for_caller(&self, _: Credentials) -> Arc<dyn StudyTrials> {
        // The channel carries this client's own token; the Orchestrator
        // forwards with it.
        Arc::new(self.clone())
    }
}
