//! The orchestrator's part of a [`super::Stack`]: its datastore, its trials,
//! and, as one of several on one datastore, its lease.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};
use tandem_models::Policy;
use tandem_orchestrator::datastore::Datastore;
use tandem_orchestrator::{
    AgentPeer, Connect, EncoderPeer, Peers, Recorder, Replicas, Trials, now_us,
};
use tandem_registry::Registry;
use tandem_serving::auth::AuthChannel;
use tandem_serving::redact::redacted;
use tandem_serving::tls::client_tls;
use tokio::task::JoinHandle;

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
        let marking = "marking the trials a stopped orchestrator left open";
        let (interrupted, replicas) = match replica {
            // One of several: the trials of this name's earlier run and of
            // orchestrators whose lease ran out.
            Some(r) => {
                let replicas = Arc::new(Replicas::new(
                    r.name,
                    r.advertise,
                    store.clone(),
                    connect_orchestrator(),
                    r.lease,
                ));
                (replicas.join().await.context(marking)?, Some(replicas))
            }
            // One orchestrator per datastore: a trial still open is one a
            // stopped orchestrator never ended.
            None => {
                let open = store.open_trials().await.context(marking)?;
                store.interrupt(&open, now_us()).await.context(marking)?;
                (open, None)
            }
        };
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
        })
    }
}
