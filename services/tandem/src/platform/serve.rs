//! What needs the trainer: `tandem up` (every service in one process), the
//! in-process platform of `tandem reproduce`, and `tandem trainer`.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Args;
use tandem_gateway::Gateway;
use tandem_proto::v1::trainer_server::TrainerServer;
use tandem_registry::Registry;
use tandem_trainer::jobs::{JobContext, Jobs, TrainerService};
use tokio::sync::watch;
use tonic::server::NamedService;
use tonic::transport::Channel;

use tandem_serve::{
    Extra, OrchestratorPart, Stack, agent, bind, cache_dir, channel, encoder, open_registry,
    publish_shipped, shutdown_signal, stop_on_signal, stopped,
};

/// Arguments of `tandem up`.
#[derive(Debug, Args)]
pub struct UpArgs {
    /// Where every gRPC service listens.
    #[arg(long, default_value = "127.0.0.1:50051", env = "TANDEM_GRPC")]
    grpc: SocketAddr,
    /// Where the operator web UI listens.
    #[arg(long, default_value = "127.0.0.1:8080", env = "TANDEM_HTTP")]
    http: SocketAddr,
    /// Data directory: the SQLite datastore, the model registry, caches.
    #[arg(long, default_value = "tandem-data", env = "TANDEM_DATA")]
    data: PathBuf,
    /// A datastore URL instead of the SQLite file in --data
    /// (`postgres://…` beyond one machine).
    #[arg(long, env = "TANDEM_DATASTORE")]
    datastore: Option<String>,
}

/// Every service in one process, on one port.
pub async fn up(args: &UpArgs) -> Result<()> {
    std::fs::create_dir_all(&args.data)
        .with_context(|| format!("cannot create {}", args.data.display()))?;
    let listener = bind(args.grpc).await?;
    let addr = listener.local_addr()?;
    let web = bind(args.http).await?;
    let web_addr = web.local_addr()?;
    let registry = open_registry(&args.data.join("registry"))?;
    publish_shipped(&registry)?;
    let url = args
        .datastore
        .clone()
        .unwrap_or_else(|| format!("sqlite://{}", args.data.join("tandem.db").display()));
    // The services reach each other over gRPC on the shared port, as they
    // would across machines.
    let own = channel(&addr.to_string())?;
    let cache = cache_dir(&args.data);
    let stack = every_service(registry, &url, &own, &cache).await?;
    // The gateway, too, is a client of the orchestrator over gRPC.
    let gateway = Gateway::new(own.clone(), Some(own));
    println!(
        "tandem: gRPC on {addr} (every service), web UI on http://{web_addr}, data in {}",
        args.data.display()
    );
    let stop = stop_on_signal();
    tokio::try_join!(stack.serve(listener, stopped(stop.clone())), async {
        tandem_gateway::serve(web, gateway, stopped(stop))
            .await
            .context("web UI")
    },)?;
    println!("tandem: stopped");
    Ok(())
}

/// Every gRPC service of `tandem up` (no web UI, no shipped models) in this
/// process, on a free loopback port, with its data in `data`: the platform
/// `tandem reproduce` runs on when no `--server` is given.
pub struct LocalPlatform {
    /// Where the services listen.
    pub addr: SocketAddr,
    stop: watch::Sender<bool>,
    task: tokio::task::JoinHandle<Result<()>>,
}

impl LocalPlatform {
    /// Starts the services.
    ///
    /// # Errors
    /// If the data directory, the registry or the datastore cannot be opened.
    pub async fn start(data: &Path) -> Result<Self> {
        std::fs::create_dir_all(data)
            .with_context(|| format!("cannot create {}", data.display()))?;
        let listener = bind(SocketAddr::from(([127, 0, 0, 1], 0))).await?;
        let addr = listener.local_addr()?;
        let registry = open_registry(&data.join("registry"))?;
        let url = format!("sqlite://{}", data.join("tandem.db").display());
        let own = channel(&addr.to_string())?;
        let cache = cache_dir(data);
        let stack = every_service(registry, &url, &own, &cache).await?;
        let (stop, stopping) = watch::channel(false);
        let task = tokio::spawn(stack.serve(listener, stopped(stopping)));
        Ok(Self { addr, stop, task })
    }

    /// Stops the services gracefully (recorded steps flushed).
    ///
    /// # Errors
    /// The server's error.
    pub async fn stop(self) -> Result<()> {
        self.stop.send_replace(true);
        self.task.await.context("the platform task failed")?
    }
}

/// Every gRPC service in one stack (`tandem up` and [`LocalPlatform`]):
/// they reach each other over gRPC on `own`, the stack's own address, as
/// they would across machines; the agent follows `shared`, the encoder
/// `cvae`, the orchestrator's surrogate `pretrain`.
async fn every_service(
    registry: Arc<Registry>,
    url: &str,
    own: &Channel,
    cache: &Path,
) -> Result<Stack> {
    Ok(Stack {
        registry: Some(Arc::clone(&registry)),
        agent: Some(agent(own.clone(), "shared", cache, Some(&registry))?),
        encoder: Some(encoder(own.clone(), "cvae", cache, Some(&registry))?),
        orchestrator: Some(
            OrchestratorPart::new(
                url,
                Some(own.clone()),
                Some(own.clone()),
                Some(own.clone()),
                cache,
                Some(&registry),
            )
            .await?,
        ),
        extra: vec![trainer(registry, Some(own.clone()))],
    })
}

/// Arguments of `tandem trainer`.
#[derive(Debug, Args)]
pub struct TrainerArgs {
    /// Listen address.
    #[arg(long, default_value = "127.0.0.1:50053")]
    listen: SocketAddr,
    /// The registry's directory (the registry is served here too).
    #[arg(long, default_value = "tandem-registry")]
    registry_dir: PathBuf,
    /// The orchestrator (for recorded trials and test trials).
    #[arg(long, env = "TANDEM_ORCHESTRATOR")]
    orchestrator: Option<String>,
    /// Do not publish the shipped models into an empty registry.
    #[arg(long)]
    no_shipped_models: bool,
}

/// The trainer and model registry alone.
pub async fn trainer_alone(args: &TrainerArgs) -> Result<()> {
    let listener = bind(args.listen).await?;
    let registry = open_registry(&args.registry_dir)?;
    if !args.no_shipped_models {
        publish_shipped(&registry)?;
    }
    let jobs = trainer(
        registry.clone(),
        args.orchestrator.as_deref().map(channel).transpose()?,
    );
    println!("tandem trainer: on {}", listener.local_addr()?);
    Stack {
        registry: Some(registry),
        extra: vec![jobs],
        ..Stack::default()
    }
    .serve(listener, shutdown_signal())
    .await
}

/// The trainer's jobs, publishing to `registry` and reading trials from the
/// orchestrator at `orchestrator`, as a service of a [`Stack`].
fn trainer(registry: Arc<Registry>, orchestrator: Option<Channel>) -> Extra {
    let jobs = Arc::new(Jobs::new(JobContext {
        registry,
        orchestrator,
    }));
    Extra {
        name: <TrainerServer<TrainerService> as NamedService>::NAME,
        add: Box::new(move |routes| {
            routes.add_service(TrainerService::new(jobs).into_server());
        }),
    }
}
