//! Assembling services into one gRPC server: all of them for `tandem up`,
//! one for `tandem agent`, `tandem orchestrator`, …; a service this crate
//! does not link (the trainer's jobs) joins as an [`Extra`]. Every server has gRPC
//! health (each service it hosts marked SERVING) and reflection, and shuts
//! down gracefully: running trials end (outcome TERMINATED), their steps are
//! flushed to the datastore, then the server stops.

use std::future;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use anyhow::{Context, Result};
use tandem_agent::{AgentService, RegistrySource};
use tandem_datastore::DatastoreService;
use tandem_encoder::{EncoderModel, EncoderService};
use tandem_models::Policy;
use tandem_orchestrator::OrchestratorService;
use tandem_proto::v1::agent_server::AgentServer;
use tandem_proto::v1::datastore_server::DatastoreServer;
use tandem_proto::v1::encoder_server::EncoderServer;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::model_registry_server::ModelRegistryServer;
use tandem_proto::v1::orchestrator_server::OrchestratorServer;
use tandem_proto::v1::studies_server::StudiesServer;
use tandem_registry::{
    ClientError, Loaded, ModelSlot, Publication, Registry, RegistryService, follow_into,
};
use tandem_serving::auth::{AuthChannel, Bearer, Guard, authed};
use tandem_serving::pipe::{PipeIncoming, serve_pipe};
use tandem_serving::redact::redacted;
use tandem_serving::standard_routes;
use tandem_serving::tls::{ServerTls, client_tls};
use tandem_studies::StudyService;
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;
use tonic::server::NamedService;
use tonic::service::RoutesBuilder;
use tonic::transport::{Channel, ClientTlsConfig, Endpoint};

mod orchestrator;

pub use orchestrator::{OrchestratorPart, ReplicaConfig};

/// The models `tandem up` publishes on first start (DESIGN §5's three
/// stages, as shipped in `services/models/assets`).
const SHIPPED: [(&str, &str, &[u8]); 3] = [
    (
        "pretrain",
        include_str!("../../models/assets/pretrain/manifest.json"),
        include_bytes!("../../models/assets/pretrain/model.safetensors"),
    ),
    (
        "cvae",
        include_str!("../../models/assets/cvae/manifest.json"),
        include_bytes!("../../models/assets/cvae/model.safetensors"),
    ),
    (
        "shared",
        include_str!("../../models/assets/shared/manifest.json"),
        include_bytes!("../../models/assets/shared/model.safetensors"),
    ),
];

/// How long the server may take to close its connections after the trials
/// have ended.
const DRAIN: Duration = Duration::from_secs(3);

/// Publishes the shipped models under names the registry does not have yet.
///
/// # Errors
/// The registry's error.
pub fn publish_shipped(registry: &Registry) -> Result<()> {
    for (name, manifest, weights) in SHIPPED {
        if registry.list(name).is_empty() {
            let shipped = Publication {
                by: "tandem (a shipped model)".to_owned(),
                ..Publication::default()
            };
            let v = registry
                .publish_with(name, manifest, weights, shipped)
                .with_context(|| format!("publishing the shipped {name} model"))?;
            tracing::info!(name, version = v.version, "published a shipped model");
        }
    }
    Ok(())
}

/// The CA this process trusts for `https://` servers besides the system's
/// roots (`--tls-ca`), set once at startup.
static TRUSTED_CA: OnceLock<Vec<u8>> = OnceLock::new();

/// Trusts `ca` (PEM) in every channel this process opens from now on (the
/// first call wins).
pub fn trust(ca: Vec<u8>) {
    let _ = TRUSTED_CA.set(ca);
}

/// A lazily connecting channel to `url` (`http://host:port`, or
/// `https://host:port` for TLS, trusting the system's roots and
/// `--tls-ca`; a bare `host:port` is `http://`), every call carrying
/// `bearer`'s token.
///
/// # Errors
/// If `url` is not a URL.
pub fn channel(url: &str, bearer: &Bearer) -> Result<AuthChannel> {
    let tls = url
        .starts_with("https://")
        .then(|| client_tls(TRUSTED_CA.get().map(Vec::as_slice)));
    connect_lazy(url, bearer, tls)
}

/// A channel from a server to itself on `addr` (its services calling each
/// other): over TLS when it serves `tls`, trusting `--tls-ca` or else its
/// own certificate, which must name `localhost`.
///
/// # Errors
/// A certificate tonic cannot use.
pub fn own_channel(
    addr: SocketAddr,
    bearer: &Bearer,
    tls: Option<&ServerTls>,
) -> Result<AuthChannel> {
    match tls {
        None => connect_lazy(&format!("http://{addr}"), bearer, None),
        Some(own) => {
            let ca = TRUSTED_CA.get().map_or(own.cert_pem(), Vec::as_slice);
            let config = client_tls(Some(ca)).domain_name("localhost");
            connect_lazy(&format!("https://{addr}"), bearer, Some(config))
        }
    }
}

fn connect_lazy(url: &str, bearer: &Bearer, tls: Option<ClientTlsConfig>) -> Result<AuthChannel> {
    Ok(authed(plain_channel(url, tls)?, bearer.clone()))
}

/// A channel that sends no token of its own (an orchestrator forwarding a
/// caller's call with the caller's).
fn plain_channel(url: &str, tls: Option<ClientTlsConfig>) -> Result<Channel> {
    let url = if url.contains("://") {
        url.to_owned()
    } else {
        format!("http://{url}")
    };
    let mut endpoint = Endpoint::from_shared(url.clone())
        .with_context(|| format!("{:?} is not a service address", redacted(&url)))?
        .tcp_nodelay(true);
    if let Some(tls) = tls {
        endpoint = endpoint
            .tls_config(tls)
            .with_context(|| format!("TLS for {}", redacted(&url)))?;
    }
    Ok(endpoint.connect_lazy())
}

/// Keeps following the registry: when the watch ends (the registry is not
/// up yet, or restarted), it starts again after a pause.
fn follow<F, Fut>(what: &'static str, watch: F)
where
    F: Fn() -> Fut + Send + 'static,
    Fut: Future<Output = Result<(), ClientError>> + Send + 'static,
{
    tokio::spawn(async move {
        loop {
            match watch().await {
                Ok(()) => tracing::info!(what, "the registry ended the watch; watching again"),
                Err(error) => {
                    tracing::warn!(what, %error, "cannot follow the registry; retrying")
                }
            }
            tokio::time::sleep(Duration::from_secs(1)).await;
        }
    });
}

/// Which services one server hosts.
#[derive(Default)]
pub struct Stack {
    /// The model registry (on disk), with its promotion gate.
    pub registry: Option<RegistryService>,
    /// The agent.
    pub agent: Option<AgentService>,
    /// The encoder.
    pub encoder: Option<EncoderService>,
    /// The orchestrator and datastore.
    pub orchestrator: Option<OrchestratorPart>,
    /// Services from crates the serving binary does not link (the trainer).
    pub extra: Vec<Extra>,
    /// Who may call them (open by default).
    pub guard: Guard,
    /// The certificate it serves TLS with, if any.
    pub tls: Option<ServerTls>,
    /// This process's own calls to the stack (see [`tandem_serving::pipe`]),
    /// served beside the listener with the same routes and guard.
    pub pipe: Option<PipeIncoming>,
}

/// A service added to a [`Stack`] from outside: its gRPC name (marked
/// SERVING in health) and how to route it.
pub struct Extra {
    /// The fully qualified service name, e.g. `tandem.v1.Trainer`.
    pub name: &'static str,
    /// Adds the service to the server's routes.
    pub add: Box<dyn FnOnce(&mut RoutesBuilder) + Send + Sync>,
}

/// The live version of `name` in a local registry: its label and directory.
fn live(registry: &Registry, name: &str) -> Option<(String, PathBuf)> {
    let (v, dir) = registry.get(name, 0).ok()?;
    Some((format!("{}:{}", v.name, v.version), dir))
}

/// A slot serving `model`: the `local` registry's live version from the
/// start when one is at hand, then each version that goes live in the
/// registry at `registry` (fetched into `cache/what`), loaded by `load`.
///
/// # Errors
/// If the local live version does not load.
fn followed<M, E>(
    what: &'static str,
    registry: Option<AuthChannel>,
    model: &str,
    cache: &Path,
    local: Option<&Registry>,
    load: fn(&Path) -> Result<M, E>,
) -> Result<Arc<ModelSlot<M>>>
where
    M: Send + Sync + 'static,
    E: std::fmt::Display + 'static,
{
    let slot = Arc::new(ModelSlot::default());
    if let Some((version, dir)) = local.and_then(|r| live(r, model)) {
        let model = load(&dir).map_err(|e| anyhow::anyhow!("loading {version}: {e}"))?;
        slot.set(Loaded { version, model });
    }
    if let Some(registry) = registry {
        let (client, name, dir, followed) = (
            ModelRegistryClient::new(registry),
            model.to_owned(),
            cache.join(what),
            Arc::clone(&slot),
        );
        follow(what, move || {
            follow_into(
                client.clone(),
                name.clone(),
                dir.clone(),
                Arc::clone(&followed),
                load,
            )
        });
    }
    Ok(slot)
}

/// An agent service following `model` in the registry at `registry` (and
/// serving the `local` registry's live version from the start, see [`followed`]);
/// `Prepare` pins versions fetched from the same registry.
///
/// # Errors
/// If the local live version does not load.
pub fn agent(
    registry: AuthChannel,
    model: &str,
    cache: &Path,
    local: Option<&Registry>,
) -> Result<AgentService> {
    let slot = followed(
        "agent",
        Some(registry.clone()),
        model,
        cache,
        local,
        Policy::load,
    )?;
    Ok(AgentService::new(
        slot,
        Some(RegistrySource {
            client: ModelRegistryClient::new(registry),
            cache: cache.join("agent-pinned"),
        }),
    ))
}

/// An encoder service following `model` in the registry at `registry`, as
/// [`agent`].
///
/// # Errors
/// If the local live version does not load.
pub fn encoder(
    registry: AuthChannel,
    model: &str,
    cache: &Path,
    local: Option<&Registry>,
) -> Result<EncoderService> {
    let slot = followed(
        "encoder",
        Some(registry),
        model,
        cache,
        local,
        EncoderModel::load,
    )?;
    Ok(EncoderService::new(slot))
}

/// Opens (creating) the registry under `dir`.
///
/// # Errors
/// If the directory cannot be used.
pub fn open_registry(dir: &Path) -> Result<Arc<Registry>> {
    Ok(Arc::new(Registry::open(dir).with_context(|| {
        format!("opening the model registry in {}", dir.display())
    })?))
}

/// Binds `addr`.
///
/// # Errors
/// If the address is taken or invalid.
pub async fn bind(addr: SocketAddr) -> Result<TcpListener> {
    TcpListener::bind(addr)
        .await
        .with_context(|| format!("cannot listen on {addr}"))
}

/// Resolves on SIGINT or SIGTERM. The handlers are installed when this is
/// called, not when it is first polled: a server calls it before it
/// announces its address, so a signal sent once the address is known
/// always shuts it down gracefully (never the default action, death).
///
/// # Panics
/// Outside a tokio runtime.
pub fn shutdown_signal() -> impl Future<Output = ()> + Send + 'static {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let handlers = (
            signal(SignalKind::interrupt()),
            signal(SignalKind::terminate()),
        );
        async move {
            match handlers {
                (Ok(mut interrupt), Ok(mut term)) => {
                    tokio::select! {
                        _ = interrupt.recv() => {}
                        _ = term.recv() => {}
                    }
                }
                _ => {
                    let _ = tokio::signal::ctrl_c().await;
                }
            }
        }
    }
    #[cfg(not(unix))]
    {
        async {
            let _ = tokio::signal::ctrl_c().await;
        }
    }
}

impl Stack {
    /// Serves every part on `listener` until `stop` resolves, then shuts
    /// down gracefully.
    ///
    /// # Errors
    /// The transport's error.
    pub async fn serve(self, listener: TcpListener, stop: impl Future<Output = ()>) -> Result<()> {
        let Stack {
            registry,
            agent,
            encoder,
            orchestrator,
            extra,
            guard,
            tls,
            pipe,
        } = self;
        let mut serving: Vec<&str> = extra.iter().map(|e| e.name).collect();
        serving.extend(names(
            registry.is_some(),
            agent.is_some(),
            encoder.is_some(),
            orchestrator.is_some(),
        ));
        let mut routes = standard_routes(&serving).await;
        if let Some(r) = registry {
            routes.add_service(r.into_server());
        }
        if let Some(agent) = agent {
            routes.add_service(agent.into_server());
        }
        if let Some(encoder) = encoder {
            routes.add_service(encoder.into_server());
        }
        if let Some(part) = &orchestrator {
            part.add_services(&mut routes);
        }
        for e in extra {
            (e.add)(&mut routes);
        }
        let lifecycle = orchestrator;
        let routes = routes.routes();
        let closing = CancellationToken::new();
        // The pipe's callers are this process's own services; it stops with
        // them, after the listener (below).
        let own_calls = pipe.map(|incoming| {
            let served = serve_pipe(incoming, routes.clone(), guard.clone(), future::pending());
            tokio::spawn(async move {
                if let Err(error) = served.await {
                    tracing::error!(%error, "serving this process's own calls failed");
                }
            })
        });
        let server = tandem_serving::serve_guarded(
            listener,
            routes,
            guard,
            tls,
            closing.clone().cancelled_owned(),
        );
        let mut server = tokio::spawn(server);
        let lost = lifecycle.as_ref().map(|part| part.lease.lost());
        let lost_lease = async {
            match &lost {
                Some(lost) => lost.cancelled().await,
                None => future::pending().await,
            }
        };
        let lease_lost = tokio::select! {
            () = stop => false,
            () = lost_lease => true,
            result = &mut server => {
                return result.context("the server task failed")?.context("serving gRPC");
            }
        };
        if let Some(part) = &lifecycle {
            part.end_trials(lease_lost).await;
        }
        closing.cancel();
        if tokio::time::timeout(DRAIN, &mut server).await.is_err() {
            tracing::info!("connections still open after {DRAIN:?}; closing them");
            server.abort();
        }
        if let Some(own_calls) = own_calls {
            own_calls.abort();
        }
        if let Some(part) = lifecycle {
            part.close(lease_lost).await;
        }
        if lease_lost {
            anyhow::bail!(
                "this orchestrator lost its lease on the datastore: another orchestrator took its trials over"
            );
        }
        Ok(())
    }
}

/// The gRPC names of the parts a stack serves.
fn names(registry: bool, agent: bool, encoder: bool, orchestrator: bool) -> Vec<&'static str> {
    let mut names = Vec::new();
    if registry {
        names.push(<ModelRegistryServer<RegistryService> as NamedService>::NAME);
    }
    if agent {
        names.push(<AgentServer<AgentService> as NamedService>::NAME);
    }
    if encoder {
        names.push(<EncoderServer<EncoderService> as NamedService>::NAME);
    }
    if orchestrator {
        names.push(<OrchestratorServer<OrchestratorService> as NamedService>::NAME);
        names.push(<DatastoreServer<DatastoreService> as NamedService>::NAME);
        names.push(<StudiesServer<StudyService> as NamedService>::NAME);
    }
    names
}

/// The cache directory for fetched models under `data`.
pub fn cache_dir(data: &Path) -> PathBuf {
    data.join("cache")
}
