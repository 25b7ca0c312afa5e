//! What a study needs of trials, and nothing more: to start an episode's
//! trial, to see how one stands, to stop one. Two implementations:
//!
//! - [`Local`]: this process's orchestrator ([`tandem_orchestrator::Trials`]),
//!   which knows the trials it runs itself;
//! - [`Remote`]: an Orchestrator over gRPC, which answers for a trial
//!   another replica on its datastore runs by asking that replica, so such a
//!   trial comes back whole rather than as a bare id.

use std::fmt::Debug;
use std::sync::Arc;

use futures_util::future::BoxFuture;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::{self, GetTrialRequest, StartTrialRequest, TerminateTrialRequest};
use tandem_serving::auth::AuthChannel;
use tonic::Status;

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
}

/// The trials of this process's orchestrator.
#[derive(Debug, Clone)]
pub struct Local(pub Arc<tandem_orchestrator::Trials>);

impl StudyTrials for Local {
    fn start(&self, spec: v1::TrialSpec) -> BoxFuture<'_, Result<v1::Trial, Status>> {
        Box::pin(async move { Ok(self.0.start(&spec).await?.to_proto()) })
    }

    fn get<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<Option<v1::Trial>, Status>> {
        Box::pin(async move { Ok(self.0.get(id).map(|h| h.to_proto())) })
    }

    fn terminate<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<(), Status>> {
        Box::pin(async move {
            if let Some(handle) = self.0.get(id) {
                handle.terminate();
            }
            Ok(())
        })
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
            match client.get_trial(request).await {
                Ok(trial) => Ok(Some(trial.into_inner())),
                Err(status) if status.code() == tonic::Code::NotFound => Ok(None),
                Err(status) => Err(status),
            }
        })
    }

    fn terminate<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<(), Status>> {
        let mut client = self.0.clone();
        Box::pin(async move {
            let request = TerminateTrialRequest { id: id.to_owned() };
            match client.terminate_trial(request).await {
                Ok(_) => Ok(()),
                Err(status) if status.code() == tonic::Code::NotFound => Ok(()),
                Err(status) => Err(status),
            }
        })
    }
}
