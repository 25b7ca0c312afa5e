//! What needs the trainer: every service in one process ([`App`]: `tandem
//! up`, the platform of `tandem reproduce`, the tests'), and `tandem trainer`.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Args;
use tandem_gateway::{Gateway, GatewayOptions};
use tandem_proto::v1::trainer_server::TrainerServer;
use tandem_registry::{Registry, RegistryService};
use tandem_serving::auth::{AuthChannel, Bearer, Guard, authed, fresh_token};
use tandem_serving::pipe;
use tandem_serving::tls::ServerTls;
use tandem_trainer::jobs::{JobContext, Jobs, Journal, PromotionGate, TrainerService};
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;
use tonic::server::NamedService;

use tandem_serve::{
    Extra, GuardArgs, MetricsArg, OrchestratorPart, ServiceAccess, Stack, WebArgs, agent, bind,
    cache_dir, channel, encoder, listen, open_registry, own_channel, publish_shipped,
    shutdown_signal, stop_on_signal,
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
    #[arg(long, env = "TANDEM_DATASTORE", hide_env_values = true)]
    datastore: Option<String>,
    #[command(flatten)]
    web: WebArgs,
    #[command(flatten)]
    guard: GuardArgs,
    #[command(flatten)]
    metrics: MetricsArg,
}

/// Every service in one process, on one port, until SIGINT or SIGTERM.
pub async fn up(args: &UpArgs) -> Result<()> {
    args.web.check(
        args.http,
        args.guard.guarded(),
        args.guard.tls.tls_cert.is_some(),
    )?;
    let app = App::start(&AppConfig {
        grpc: args.grpc,
        http: Some(args.http),
        data: args.data.clone(),
        datastore: args.datastore.clone(),
        shipped_models: true,
        web: args.web.options(),
        guard: args.guard.clone(),
    })
    .await?;
    let scheme = if args.guard.tls.tls_cert.is_some() {
        "https"
    } else {
        "http"
    };
    let metrics = args.metrics.start().await?;
    let stop = stop_on_signal();
    println!(
        "tandem: gRPC on {} (every service), web UI on {scheme}://{}, data in {}{metrics}",
        app.grpc,
        app.web.map(|w| w.to_string()).unwrap_or_default(),
        args.data.display()
    );
    app.run_until(stop.cancelled_owned()).await?;
    println!("tandem: stopped");
    Ok(())
}

/// What an [`App`] runs with.
#[derive(Debug, Clone)]
pub struct AppConfig {
    /// Where every gRPC service listens (port 0: any free port).
    pub grpc: SocketAddr,
    /// Where the operator web UI listens; none: no web UI.
    pub http: Option<SocketAddr>,
    /// Data directory: the SQLite datastore, the model registry, caches.
    pub data: PathBuf,
    /// A datastore URL instead of the SQLite file in `data`.
    pub datastore: Option<String>,
    /// Publish the shipped models into an empty registry.
    pub shipped_models: bool,
    /// What the web UI accepts.
    pub web: GatewayOptions,
    /// Who the gRPC services let in (open by default: on loopback only).
    pub guard: GuardArgs,
}

impl AppConfig {
    /// Everything on free loopback ports, data in `data`, the shipped
    /// models published: `tandem up` as a test or a program starts it.
    pub fn local(data: &Path) -> Self {
        let any = SocketAddr::from(([127, 0, 0, 1], 0));
        Self {
            grpc: any,
            http: Some(any),
            data: data.to_owned(),
            datastore: None,
            shipped_models: true,
            web: GatewayOptions::default(),
            guard: GuardArgs::default(),
        }
    }
}

/// Every service of `tandem up` running in this process: the gRPC stack on
/// one port and, when configured, the web UI. `tandem up` is one; so is the
/// platform `tandem reproduce` runs on without `--server`, and the one the
/// end-to-end tests start (`App::start(&AppConfig::local(dir))`): real
/// servers on real ports, their addresses known without reading output.
pub struct App {
    /// Where the gRPC services listen.
    pub grpc: SocketAddr,
    /// Where the web UI listens.
    pub web: Option<SocketAddr>,
    stop: CancellationToken,
    task: tokio::task::JoinHandle<Result<()>>,
}

impl App {
    /// Starts the services.
    ///
    /// # Errors
    /// If an address is taken, or the data directory, the registry or the
    /// datastore cannot be opened.
    pub async fn start(config: &AppConfig) -> Result<Self> {
        let data = &config.data;
        std::fs::create_dir_all(data)
            .with_context(|| format!("cannot create {}", data.display()))?;
        // With tokens the services' calls to each other carry one of the
        // process's own, made for this run and kept nowhere.
        let own_token = config.guard.guarded().then(fresh_token);
        let guard = config.guard.guard(config.grpc, own_token.as_deref())?;
        let listener = bind(config.grpc).await?;
        let grpc = listener.local_addr()?;
        let web = match config.http {
            Some(addr) => Some(bind(addr).await?),
            None => None,
        };
        let web_addr = web.as_ref().map(TcpListener::local_addr).transpose()?;
        let registry = open_registry(&data.join("registry"))?;
        if config.shipped_models {
            publish_shipped(&registry)?;
        }
        let url = config
            .datastore
            .clone()
            .unwrap_or_else(|| format!("sqlite://{}", data.join("tandem.db").display()));
        // The services reach each other over gRPC, as they would across
        // machines: on the shared port, and the orchestrator's calls of
        // every step through memory (the same HTTP/2, guard and token).
        let tls = config.guard.tls.server()?;
        let bearer = Bearer::new(own_token.as_deref())?;
        let (pipe, own_calls) = pipe::pipe();
        let own = Own {
            network: own_channel(grpc, &bearer, tls.as_ref())?,
            pipe: authed(pipe.channel(), bearer),
        };
        let web_tls = tls.clone();
        let jobs = Journal::new(data.join("jobs.json"));
        let mut stack =
            every_service(registry, &url, &own, &cache_dir(data), guard, tls, jobs).await?;
        stack.pipe = Some(own_calls);
        let own = own.network;
        let stop = CancellationToken::new();
        let stopping = stop.clone();
        // With tokens the web UI has logins: the same file's tokens.
        let web_options = GatewayOptions {
            logins: match &config.guard.tokens {
                Some(file) => Some(Guard::from_file(file, &[])?),
                None => None,
            },
            https: web_tls.is_some(),
            ..config.web.clone()
        };
        let task = tokio::spawn(async move {
            match web {
                // The gateway, too, is a client of the orchestrator over gRPC.
                Some(web) => {
                    let gateway = Gateway::with_options(own.clone(), Some(own), web_options);
                    tokio::try_join!(
                        stack.serve(listener, stopping.clone().cancelled_owned()),
                        async {
                            tandem_gateway::serve(
                                web,
                                gateway,
                                web_tls.as_ref(),
                                stopping.cancelled_owned(),
                            )
                            .await
                            .context("web UI")
                        }
                    )
                    .map(|_| ())
                }
                None => stack.serve(listener, stopping.cancelled_owned()).await,
            }
        });
        Ok(Self {
            grpc,
            web: web_addr,
            stop,
            task,
        })
    }

    /// Stops the services gracefully: running trials end, recorded steps
    /// are flushed.
    ///
    /// # Errors
    /// The servers' error.
    pub async fn stop(self) -> Result<()> {
        self.run_until(std::future::ready(())).await
    }

    /// Serves until `stop` resolves, then stops gracefully; returns early
    /// with the error if a server fails first.
    ///
    /// # Errors
    /// The servers' error.
    pub async fn run_until(mut self, stop: impl Future<Output = ()>) -> Result<()> {
        tokio::select! {
            () = stop => {}
            result = &mut self.task => return result.context("the platform task failed")?,
        }
        self.stop.cancel();
        self.task.await.context("the platform task failed")?
    }
}

/// How the services of one [`App`] call each other.
struct Own {
    /// Over the stack's own address.
    network: AuthChannel,
    /// Through memory ([`pipe`]): the orchestrator's calls of every step.
    pipe: AuthChannel,
}

/// Every gRPC service in one stack (an [`App`]):
/// they reach each other over gRPC on `own`, as they would across
/// machines; the agent follows `shared`, the encoder `cvae`, the
/// orchestrator's surrogate `pretrain`; `guard` checks every call.
async fn every_service(
    registry: Arc<Registry>,
    url: &str,
    own: &Own,
    cache: &Path,
    guard: Guard,
    tls: Option<ServerTls>,
    jobs: Journal,
) -> Result<Stack> {
    Ok(Stack {
        registry: Some(gated(&registry)),
        agent: Some(agent(
            own.network.clone(),
            "shared",
            cache,
            Some(&registry),
        )?),
        encoder: Some(encoder(
            own.network.clone(),
            "cvae",
            cache,
            Some(&registry),
        )?),
        orchestrator: Some(
            OrchestratorPart::new(
                url,
                Some(own.pipe.clone()),
                Some(own.pipe.clone()),
                Some(own.network.clone()),
                cache,
                Some(&registry),
                None,
            )
            .await?,
        ),
        extra: vec![trainer(registry, Some(own.network.clone()), jobs)?],
        guard,
        tls,
        pipe: None,
    })
}

/// Arguments of `tandem trainer`.
#[derive(Debug, Args)]
pub struct TrainerArgs {
    /// Listen address (unless the process is handed a socket: systemd
    /// socket activation, `LISTEN_FDS`).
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
    #[command(flatten)]
    access: ServiceAccess,
    #[command(flatten)]
    metrics: MetricsArg,
}

/// The trainer and model registry alone.
pub async fn trainer_alone(args: &TrainerArgs) -> Result<()> {
    let listener = listen(args.listen).await?;
    let guard = args.access.guard.guard(listener.local_addr()?, None)?;
    let registry = open_registry(&args.registry_dir)?;
    if !args.no_shipped_models {
        publish_shipped(&registry)?;
    }
    let jobs = trainer(
        registry.clone(),
        args.orchestrator
            .as_deref()
            .map(|o| channel(o, &args.access.token.bearer()?))
            .transpose()?,
        Journal::new(args.registry_dir.join("jobs.json")),
    )?;
    let metrics = args.metrics.start().await?;
    let stop = shutdown_signal();
    println!("tandem trainer: on {}{metrics}", listener.local_addr()?);
    Stack {
        registry: Some(gated(&registry)),
        extra: vec![jobs],
        guard,
        tls: args.access.guard.tls.server()?,
        ..Stack::default()
    }
    .serve(listener, stop)
    .await
}

/// The registry's service, its promotions passing the trainer's gate.
fn gated(registry: &Arc<Registry>) -> RegistryService {
    let gate = PromotionGate::new(Arc::clone(registry));
    RegistryService::new(Arc::clone(registry), Some(Arc::new(gate)))
}

/// The trainer's jobs, publishing to `registry`, reading trials from the
/// orchestrator at `orchestrator` and kept in `journal`, as a service of a
/// [`Stack`].
fn trainer(
    registry: Arc<Registry>,
    orchestrator: Option<AuthChannel>,
    journal: Journal,
) -> Result<Extra> {
    let context = JobContext {
        registry,
        orchestrator,
    };
    let jobs = Arc::new(Jobs::with_journal(context, journal)?);
    Ok(Extra {
        name: <TrainerServer<TrainerService> as NamedService>::NAME,
        add: Box::new(move |routes| {
            routes.add_service(TrainerService::new(jobs).into_server());
        }),
    })
}
