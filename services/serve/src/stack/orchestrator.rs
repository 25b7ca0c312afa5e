//! The orchestrator's part of a [`super::Stack`]: its datastore, its trials,
//! and, as one of several on one datastore, its lease.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};
use tandem_datastore::{Claim, Datastore, DatastoreService, Lease, Recorder};
use tandem_models::Policy;
use tandem_orchestrator::{
    AgentPeer, Connect, EncoderPeer, LEASE, OrchestratorService, Peers, Replicas, Trials,
};
use tandem_registry::Registry;
use tandem_serving::auth::AuthChannel;
use tandem_serving::redact::redacted;
use tandem_serving::tls::client_tls;
use tandem_studies::{Local, StudyService};
use tokio::task::JoinHandle;
use tokio_util::sync::CancellationToken;
use tonic::service::RoutesBuilder;

use super::{TRUSTED_CA, followed, plain_channel};

/// How other orchestrators are reached: over TLS (trusting `--tls-ca`)
/// for `https://` addresses.
fn connect_orchestrator() -> Connect {
    Arc::new(|url: &str| {
        let tls = url
            .starts_with("https://")
            .then(|| client_tls(TRUSTED_CA.get().map(Vec::as_slice)));
        plain_channel(url, tls).map_err(|e| format!("{e:#}"))
    })
}

/// One orchestrator of several on one datastore (`--replica`).
#[derive(Debug, Clone)]
pub struct ReplicaConfig {
    /// Its name, which begins its trials' ids.
    pub name: String,
    /// Where the others reach it (`https://host:port`).
    pub advertise: String,
    /// How long its lease holds unrenewed.
    pub lease: Duration,
}

/// The orchestrator's part of a server.
pub struct OrchestratorPart {
    pub(super) trials: Arc<Trials>,
    pub(super) store: Datastore,
    pub(super) recorder: Recorder,
    pub(super) writer: JoinHandle<()>,
    pub(super) replicas: Option<Arc<Replicas>>,
    /// Its lease on the datastore, kept alive until `keeping` is cancelled.
    pub(super) lease: Lease,
    pub(super) keeping: CancellationToken,
}

impl OrchestratorPart {
    /// Connects the datastore at `url` and makes the trial lifecycle over
    /// the agent and encoder at `agent`/`encoder`; the surrogate follows the
    /// registry's `pretrain` model.
    ///
    /// # Errors
    /// If the datastore cannot be opened.
    pub async fn new(
        url: &str,
        agent: Option<AuthChannel>,
        encoder: Option<AuthChannel>,
        registry: Option<AuthChannel>,
        cache: &Path,
        local: Option<&Registry>,
        replica: Option<ReplicaConfig>,
    ) -> Result<Self> {
        let store = Datastore::connect(url)
            .await
            .with_context(|| format!("opening the datastore {}", redacted(url)))?;
        // The sole orchestrator of the datastore, or one of several: either
        // way it owns trials only through its lease (and the trials of the
        // stopped holders it takes over are marked interrupted).
        let claim = Claim {
            name: replica.as_ref().map(|r| r.name.clone()),
            address: replica
                .as_ref()
                .map(|r| r.advertise.clone())
                .unwrap_or_default(),
            lease: replica.as_ref().map_or(LEASE, |r| r.lease),
        };
        let (lease, interrupted) = store
            .claim(&claim)
            .await
            .context("taking this orchestrator's lease on the datastore")?;
        // Every recording write of this orchestrator is fenced by the lease.
        let store = lease.store().clone();
        let keeping = CancellationToken::new();
        tokio::spawn(lease.clone().keep_alive(keeping.clone()));
        let replicas =
            replica.map(|r| Arc::new(Replicas::new(r.name, store.clone(), connect_orchestrator())));
        if !interrupted.is_empty() {
            tracing::warn!(
                trials = interrupted.len(),
                "trials left open by a stopped orchestrator marked interrupted"
            );
        }
        let (recorder, writer) = Recorder::start(store.clone());
        let surrogate = followed(
            "surrogate",
            registry,
            "pretrain",
            cache,
            local,
            Policy::load,
        )?;
        let peers = Peers {
            agent: agent.map(AgentPeer::new),
            encoder: encoder.map(EncoderPeer::new),
            surrogate,
        };
        let trials = Trials::new(peers, Some(store.clone()), Some(recorder.clone()));
        let trials = Arc::new(match &replicas {
            Some(r) => trials.named(r.name()),
            None => trials,
        });
        Ok(Self {
            trials,
            store,
            recorder,
            writer,
            replicas,
            lease,
            keeping,
        })
    }

    /// Adds the orchestrator's services to `routes`: trials, the datastore,
    /// and studies (played on this orchestrator's trials).
    pub(super) fn add_services(&self, routes: &mut RoutesBuilder) {
        let service = OrchestratorService::new(Arc::clone(&self.trials));
        let service = match &self.replicas {
            Some(r) => service.with_replicas(Arc::clone(r)),
            None => service,
        };
        routes.add_service(service.into_server());
        routes.add_service(
            DatastoreService::new(self.store.clone(), Some(self.recorder.commits())).into_server(),
        );
        let trials = Local::new(Arc::clone(&self.trials)).with_replicas(self.replicas.clone());
        let trials = Arc::new(trials);
        routes.add_service(StudyService::new(self.store.clone(), trials).into_server());
    }

    /// Ends the running trials: on shutdown, or when the lease was lost
    /// (their clients are told).
    pub(super) async fn end_trials(&self, lease_lost: bool) {
        if lease_lost {
            tracing::error!(
                "this orchestrator's lease on the datastore was taken over: its trials end, their clients are told, and it stops"
            );
            self.trials.lose_lease().await;
        } else {
            tracing::info!("shutting down: ending running trials");
            self.trials.shutdown().await;
        }
    }

    /// Writes what the recorder holds, stops keeping the lease (and gives it
    /// up, when it was not lost), and closes the datastore.
    pub(super) async fn close(self, lease_lost: bool) {
        let OrchestratorPart {
            store,
            recorder,
            writer,
            lease,
            keeping,
            ..
        } = self;
        recorder.close(writer).await;
        keeping.cancel();
        // Its trials have ended: the others need not wait for the lease
        // (a lost lease is no longer this orchestrator's to give up).
        if !lease_lost && let Err(e) = lease.release().await {
            tracing::warn!(error = %e, "cannot give up this orchestrator's lease");
        }
        store.close().await;
    }
}
