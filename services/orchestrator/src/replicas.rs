//! Several orchestrators on one datastore (PostgreSQL). A trial is a task in
//! the orchestrator that started it, so its id begins with that
//! orchestrator's name (`NAME.UUID`). Each orchestrator holds a lease in the
//! datastore's `replicas` table with the address the others reach it at,
//! renewed a few times a lease; a call about a trial another live
//! orchestrator owns is forwarded there with the caller's own credentials
//! (see [`crate::OrchestratorService`]). When an orchestrator's lease runs
//! out (it crashed, or was killed), the first of the others to notice marks
//! its open trials interrupted. The datastore's migrations take a lock, so
//! orchestrators starting together migrate once.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex, Weak};
use std::time::Duration;

use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tonic::metadata::{Ascii, MetadataValue};
use tonic::transport::Channel;
use tonic::{Request, Status};

use crate::convert::now_us;
use crate::datastore::{Datastore, DatastoreError};

/// How long a lease holds without being renewed, by default.
pub const LEASE: Duration = Duration::from_secs(10);

/// Opens a channel to another orchestrator's address (with the server's TLS
/// trust); the error says why it cannot.
pub type Connect = Arc<dyn Fn(&str) -> Result<Channel, String> + Send + Sync>;

/// The metadata key a forwarded call carries, so that its receiver answers
/// from its own trials only.
pub const FORWARDED: &str = "x-tandem-forwarded";

/// This orchestrator among the others on its datastore.
pub struct Replicas {
    name: String,
    address: String,
    store: Datastore,
    connect: Connect,
    lease: Duration,
    channels: Mutex<HashMap<String, Channel>>,
}

impl std::fmt::Debug for Replicas {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Replicas")
            .field("name", &self.name)
            .field("address", &self.address)
            .field("lease", &self.lease)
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
    /// Orchestrator `name`, reached by the others at `address`, on `store`.
    pub fn new(
        name: String,
        address: String,
        store: Datastore,
        connect: Connect,
        lease: Duration,
    ) -> Self {
        Self {
            name,
            address,
            store,
            connect,
            lease,
            channels: Mutex::default(),
        }
    }

    /// This orchestrator's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Takes this orchestrator's place: marks interrupted the trials left
    /// open by an earlier run under this name, by orchestrators whose lease
    /// ran out, and by orchestrators from before names (ids without one);
    /// then takes the lease and keeps renewing it. Returns the trials
    /// marked.
    ///
    /// # Errors
    /// The datastore's.
    pub async fn join(self: &Arc<Self>) -> Result<Vec<String>, DatastoreError> {
        let now = now_us();
        let alive: HashSet<String> = self
            .store
            .live_replicas(now)
            .await?
            .into_iter()
            .map(|(name, _)| name)
            .filter(|name| *name != self.name)
            .collect();
        let orphans: Vec<String> = self
            .store
            .open_trials()
            .await?
            .into_iter()
            .filter(|id| owner(id).is_none_or(|o| !alive.contains(o)))
            .collect();
        self.store.interrupt(&orphans, now).await?;
        self.renew().await?;
        let weak = Arc::downgrade(self);
        tokio::spawn(keep_lease(weak, self.lease / 3));
        Ok(orphans)
    }

    async fn renew(&self) -> Result<(), DatastoreError> {
        let until = now_us() + i64::try_from(self.lease.as_micros()).unwrap_or(i64::MAX);
        self.store
            .renew_replica(&self.name, &self.address, until)
            .await
    }

    /// Marks interrupted the open trials of every orchestrator whose lease
    /// ran out (this one takes each such orchestrator from the table first,
    /// so only one of the survivors does it).
    async fn sweep(&self) -> Result<(), DatastoreError> {
        let now = now_us();
        let gone = self.store.take_expired_replicas(now).await?;
        if gone.is_empty() {
            return Ok(());
        }
        let orphans: Vec<String> = self
            .store
            .open_trials()
            .await?
            .into_iter()
            .filter(|id| owner(id).is_some_and(|o| gone.iter().any(|g| g == o)))
            .collect();
        self.store.interrupt(&orphans, now).await?;
        tracing::warn!(orchestrators = ?gone, trials = orphans.len(), "orchestrators stopped renewing their lease; their open trials are marked interrupted");
        Ok(())
    }

    /// Gives the lease up (at shutdown, after this orchestrator's trials
    /// ended): the others stop forwarding here at once.
    ///
    /// # Errors
    /// The datastore's.
    pub async fn leave(&self) -> Result<(), DatastoreError> {
        self.store.remove_replica(&self.name).await
    }

    /// A client of the live orchestrator that owns trial `id`, if another
    /// one does; `None` for this orchestrator's trials, and for trials whose
    /// orchestrator is gone (the datastore answers for those).
    ///
    /// # Errors
    /// UNAVAILABLE when the owner's address cannot be used, INTERNAL when
    /// the datastore cannot be read.
    pub async fn owner_of(&self, id: &str) -> Result<Option<OrchestratorClient<Channel>>, Status> {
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
    pub async fn others(&self) -> Result<Vec<OrchestratorClient<Channel>>, Status> {
        self.live_others()
            .await?
            .iter()
            .map(|(_, address)| self.client(address))
            .collect()
    }

    async fn live_others(&self) -> Result<Vec<(String, String)>, Status> {
        let live = self
            .store
            .live_replicas(now_us())
            .await
            .map_err(Status::from)?;
        Ok(live.into_iter().filter(|(n, _)| *n != self.name).collect())
    }

    fn client(&self, address: &str) -> Result<OrchestratorClient<Channel>, Status> {
        let mut channels = self.channels.lock().unwrap_or_else(|e| e.into_inner());
        let channel = match channels.get(address) {
            Some(c) => c.clone(),
            None => {
                let c = (self.connect)(address).map_err(|e| {
                    // Its address is the deployment's, not the caller's
                    // business: in the log only.
                    tracing::error!(%address, error = %e, "cannot open a channel to another orchestrator");
                    Status::unavailable("the orchestrator that runs this trial cannot be reached")
                })?;
                channels.insert(address.to_owned(), c.clone());
                c
            }
        };
        Ok(OrchestratorClient::new(channel))
    }
}

/// Renews the lease every `every` and sweeps the others' while this
/// orchestrator runs (until its [`Replicas`] is dropped).
async fn keep_lease(replicas: Weak<Replicas>, every: Duration) {
    loop {
        tokio::time::sleep(every).await;
        let Some(me) = replicas.upgrade() else {
            return;
        };
        if let Err(e) = me.renew().await {
            tracing::error!(error = %e, "cannot renew this orchestrator's lease");
        }
        if let Err(e) = me.sweep().await {
            tracing::error!(error = %e, "cannot check the other orchestrators' leases");
        }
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
