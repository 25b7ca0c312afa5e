//! Several orchestrators on one datastore (PostgreSQL). A trial is a task in
//! the orchestrator that started it, so its id begins with that
//! orchestrator's name (`NAME.UUID`). Each orchestrator holds a lease under
//! its name with the address the others reach it at (the datastore's
//! [`tandem_datastore::Lease`]: its epoch fences every write of its trials,
//! and a lease that runs out has its open trials marked interrupted by the
//! first of the others to notice); a call about a trial another live
//! orchestrator owns is forwarded there with the caller's own credentials
//! (see [`crate::OrchestratorService`]). The datastore's migrations take a
//! lock, so orchestrators starting together migrate once.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tandem_datastore::{Datastore, DatastoreError, now_us};
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tonic::Request;
use tonic::metadata::{Ascii, MetadataValue};
use tonic::transport::Channel;

/// How long a lease holds without being renewed, by default.
pub const LEASE: Duration = Duration::from_secs(10);

/// Opens a channel to another orchestrator's address (with the server's TLS
/// trust); the error says why it cannot.
pub type Connect = Arc<dyn Fn(&str) -> Result<Channel, String> + Send + Sync>;

/// Why another orchestrator cannot be asked about a trial.
#[derive(Debug, thiserror::Error)]
pub enum ReplicaError {
    /// The live orchestrators cannot be read from the datastore.
    #[error(transparent)]
    Datastore(#[from] DatastoreError),
    /// The owner's address cannot be used (why is logged, not told: the
    /// address is the deployment's, not the caller's business).
    #[error("the orchestrator that runs this trial cannot be reached")]
    Unreachable,
}

/// The metadata key a forwarded call carries, so that its receiver answers
/// from its own trials only.
pub const FORWARDED: &str = "x-tandem-forwarded";

/// This orchestrator among the others on its datastore.
pub struct Replicas {
    name: String,
    store: Datastore,
    connect: Connect,
    channels: Mutex<HashMap<String, Channel>>,
}

impl std::fmt::Debug for Replicas {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Replicas")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

/// Whether `name` can name an orchestrator: 1–63 lowercase letters, digits
/// and `-` (it begins every trial id, up to the `.`).
pub fn valid_name(name: &str) -> bool {
    (1..=63).contains(&name.len())
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')
}

/// The orchestrator a trial id names, if it names one.
pub fn owner(id: &str) -> Option<&str> {
    id.split_once('.').map(|(owner, _)| owner)
}

impl Replicas {
    /// Orchestrator `name` on `store` (where it holds its lease under that
    /// name).
    pub fn new(name: String, store: Datastore, connect: Connect) -> Self {
        Self {
            name,
            store,
            connect,
            channels: Mutex::default(),
        }
    }

    /// This orchestrator's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// A client of the live orchestrator that owns trial `id`, if another
    /// one does; `None` for this orchestrator's trials, and for trials whose
    /// orchestrator is gone (the datastore answers for those).
    ///
    /// # Errors
    /// [`ReplicaError::Unreachable`] when the owner's address cannot be
    /// used, the datastore's error when it cannot be read.
    pub async fn owner_of(
        &self,
        id: &str,
    ) -> Result<Option<OrchestratorClient<Channel>>, ReplicaError> {
        let Some(owner) = owner(id).filter(|o| *o != self.name) else {
            return Ok(None);
        };
        let live = self.live_others().await?;
        match live.into_iter().find(|(name, _)| name == owner) {
            Some((_, address)) => self.client(&address).map(Some),
            None => Ok(None),
        }
    }

    /// Clients of every other live orchestrator.
    ///
    /// # Errors
    /// As [`Replicas::owner_of`].
    pub async fn others(&self) -> Result<Vec<OrchestratorClient<Channel>>, ReplicaError> {
        self.live_others()
            .await?
            .iter()
            .map(|(_, address)| self.client(address))
            .collect()
    }

    async fn live_others(&self) -> Result<Vec<(String, String)>, ReplicaError> {
        let live = self.store.live_replicas(now_us()).await?;
        Ok(live.into_iter().filter(|(n, _)| *n != self.name).collect())
    }

    fn client(&self, address: &str) -> Result<OrchestratorClient<Channel>, ReplicaError> {
        let mut channels = self.channels.lock().unwrap_or_else(|e| e.into_inner());
        let channel = match channels.get(address) {
            Some(c) => c.clone(),
            None => {
                let c = (self.connect)(address).map_err(|e| {
                    // Its address is the deployment's, not the caller's
                    // business: in the log only.
                    tracing::error!(%address, error = %e, "cannot open a channel to another orchestrator");
                    ReplicaError::Unreachable
                })?;
                channels.insert(address.to_owned(), c.clone());
                c
            }
        };
        Ok(OrchestratorClient::new(channel))
    }
}

/// The caller's credentials, passed on with a forwarded call.
pub type Credentials = Option<MetadataValue<Ascii>>;

/// The caller's credentials, and whether the call was forwarded here.
pub fn credentials<T>(request: &Request<T>) -> (Credentials, bool) {
    (
        request.metadata().get("authorization").cloned(),
        request.metadata().contains_key(FORWARDED),
    )
}

/// `message` as a call to another orchestrator, with the caller's
/// credentials, marked so that it is not forwarded again.
pub fn forward<M>(credentials: Credentials, message: M) -> Request<M> {
    let mut request = Request::new(message);
    if let Some(auth) = credentials {
        request.metadata_mut().insert("authorization", auth);
    }
    request
        .metadata_mut()
        .insert(FORWARDED, MetadataValue::from_static("1"));
    request
}
