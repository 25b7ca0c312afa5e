//! The serving services alone: `orchestrator`, `agent`, `encoder`,
//! `gateway` (of `tandem` and `tandem-serve` alike).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;
use tandem_gateway::guard::Access;
use tandem_gateway::{ABANDON_AFTER, Gateway, GatewayOptions, MAX_SESSIONS};
use tandem_serving::auth::Guard;
use tokio_util::sync::CancellationToken;

use crate::access::{ServiceAccess, TlsArgs, TokenArg};
use crate::listen::listen;
use crate::metrics::MetricsArg;
use crate::stack::{
    OrchestratorPart, ReplicaConfig, Stack, agent, channel, encoder, shutdown_signal,
};

/// Cancelled on SIGINT or SIGTERM (one signal for several servers).
pub fn stop_on_signal() -> CancellationToken {
    let stop = CancellationToken::new();
    let signal = shutdown_signal();
    let cancel = stop.clone();
    tokio::spawn(async move {
        signal.await;
        cancel.cancel();
    });
    stop
}

/// What the web UI accepts (of `tandem gateway` and `tandem up`).
#[derive(Debug, Clone, Args)]
pub struct WebArgs {
    /// A host name the web UI answers to besides IP addresses and
    /// `localhost` (a guard against DNS rebinding); `*` for any. Repeatable.
    #[arg(
        long = "allowed-host",
        env = "TANDEM_ALLOWED_HOSTS",
        value_delimiter = ','
    )]
    allowed_hosts: Vec<String>,
    /// An origin (`https://ui.lab.example`) whose pages may call the web UI
    /// besides its own. Repeatable.
    #[arg(
        long = "allowed-origin",
        env = "TANDEM_ALLOWED_ORIGINS",
        value_delimiter = ','
    )]
    allowed_origins: Vec<String>,
    /// WebSocket sessions open at once, at most.
    #[arg(long, default_value_t = MAX_SESSIONS)]
    max_sessions: usize,
    /// The address of a proxy in front of the web UI (an ingress) whose
    /// `X-Forwarded-For` names the client: participant code lookups are
    /// throttled per client address. Repeatable.
    #[arg(
        long = "trusted-proxy",
        env = "TANDEM_TRUSTED_PROXIES",
        value_delimiter = ','
    )]
    trusted_proxies: Vec<std::net::IpAddr>,
    /// Seconds a trial waits for its operator's page to come back after it
    /// closed before the web UI stops the trial (0: it waits for ever).
    #[arg(long, default_value_t = ABANDON_AFTER.as_secs())]
    abandon_after: u64,
    /// Serve the web UI without logins on an address other machines reach
    /// (refused otherwise): anyone who reaches it may start, play and stop
    /// trials and start training jobs. With `--tokens` it has logins.
    #[arg(long)]
    open_web: bool,
    /// Serve the web UI's logins over plain HTTP on an address other
    /// machines reach (refused otherwise: tokens and session cookies would
    /// cross the network in clear text), for a TLS-terminating proxy in
    /// front of it.
    #[arg(long)]
    insecure_http: bool,
}

impl WebArgs {
    /// Refuses a web UI on an address other machines reach without logins
    /// unless `--open-web` says to (its page calls the services with the
    /// gateway's own token, whoever loads it), and one with logins
    /// (`logins`) over plain HTTP (`https` false) unless `--insecure-http`
    /// says to.
    ///
    /// # Errors
    /// What to do instead.
    pub fn check(&self, addr: SocketAddr, logins: bool, https: bool) -> Result<()> {
        if addr.ip().is_loopback() {
            return Ok(());
        }
        if !logins && !self.open_web {
            bail!(
                "refusing to serve the web UI on {addr} with no logins: anyone who reaches it could \
                 start, play and stop trials and start training jobs. Give --tokens FILE (its \
                 tokens log in), or --open-web to serve it open"
            );
        }
        if logins && !https && !self.insecure_http {
            bail!(
                "refusing to serve the web UI's logins over plain HTTP on {addr}: tokens and \
                 session cookies would cross the network in clear text. Give --tls-cert and \
                 --tls-key (HTTPS), or --insecure-http behind a proxy that terminates TLS"
            );
        }
        Ok(())
    }

    /// The gateway's options.
    pub fn options(&self) -> GatewayOptions {
        GatewayOptions {
            access: Access {
                allowed_hosts: self.allowed_hosts.clone(),
                allowed_origins: self.allowed_origins.clone(),
            },
            max_sessions: self.max_sessions,
            logins: None,
            https: false,
            abandon_after: (self.abandon_after > 0)
                .then(|| Duration::from_secs(self.abandon_after)),
            trusted_proxies: self.trusted_proxies.clone(),
        }
    }
}

/// Arguments of `tandem gateway`.
#[derive(Debug, Args)]
pub struct GatewayArgs {
    /// Where the web UI listens (unless the process is handed a socket:
    /// systemd socket activation, `LISTEN_FDS`).
    #[arg(long, default_value = "127.0.0.1:8080")]
    listen: SocketAddr,
    /// The orchestrator.
    #[arg(long, env = "TANDEM_ORCHESTRATOR")]
    orchestrator: String,
    /// The trainer (for the research page's jobs).
    #[arg(long, env = "TANDEM_TRAINER")]
    trainer: Option<String>,
    /// The token file whose tokens log in to the web UI (`tandem token
    /// add`); without one the web UI has no logins.
    #[arg(long, env = "TANDEM_TOKENS")]
    tokens: Option<PathBuf>,
    #[command(flatten)]
    web: WebArgs,
    #[command(flatten)]
    token: TokenArg,
    /// Serve HTTPS with this certificate.
    #[command(flatten)]
    tls: TlsArgs,
    #[command(flatten)]
    metrics: MetricsArg,
}

/// The operator web UI alone.
pub async fn gateway_alone(args: &GatewayArgs) -> Result<()> {
    let listener = listen(args.listen).await?;
    let tls = args.tls.server()?;
    args.web
        .check(listener.local_addr()?, args.tokens.is_some(), tls.is_some())?;
    let options = GatewayOptions {
        logins: args
            .tokens
            .as_deref()
            .map(|file| Guard::from_file(file, &[]))
            .transpose()?,
        https: tls.is_some(),
        ..args.web.options()
    };
    let bearer = args.token.bearer()?;
    let gateway = Gateway::with_options(
        channel(&args.orchestrator, &bearer)?,
        args.trainer
            .as_deref()
            .map(|t| channel(t, &bearer))
            .transpose()?,
        options,
    );
    let scheme = if tls.is_some() { "https" } else { "http" };
    let metrics = args.metrics.start().await?;
    let stop = shutdown_signal();
    println!(
        "tandem gateway: on {scheme}://{}{metrics}",
        listener.local_addr()?
    );
    tandem_gateway::serve(listener, gateway, tls.as_ref(), stop)
        .await
        .context("web UI")
}

/// Arguments of `tandem orchestrator`.
#[derive(Debug, Args)]
pub struct OrchestratorArgs {
    /// Listen address (unless the process is handed a socket: systemd
    /// socket activation, `LISTEN_FDS`).
    #[arg(long, default_value = "127.0.0.1:50051")]
    listen: SocketAddr,
    /// The agent service.
    #[arg(long, env = "TANDEM_AGENT")]
    agent: Option<String>,
    /// The encoder service.
    #[arg(long, env = "TANDEM_ENCODER")]
    encoder: Option<String>,
    /// The model registry (for the surrogate optimum).
    #[arg(long, env = "TANDEM_REGISTRY")]
    registry: Option<String>,
    /// Datastore URL: `sqlite://FILE` or `postgres://…`.
    #[arg(
        long,
        env = "TANDEM_DATASTORE",
        hide_env_values = true,
        default_value = "sqlite://tandem.db"
    )]
    datastore: String,
    /// Cache directory for fetched models.
    #[arg(long, default_value = "tandem-cache")]
    cache: PathBuf,
    #[command(flatten)]
    access: ServiceAccess,
    #[command(flatten)]
    metrics: MetricsArg,
    /// This orchestrator's name among several on one datastore
    /// (PostgreSQL): it begins its trials' ids, and the others forward
    /// calls about those trials here. Lowercase letters, digits and `-`.
    #[arg(long, env = "TANDEM_REPLICA")]
    replica: Option<String>,
    /// Where the other orchestrators reach this one (`https://host:port`);
    /// by default the address it listens on.
    #[arg(long, env = "TANDEM_ADVERTISE", requires = "replica")]
    advertise: Option<String>,
    /// Seconds this orchestrator's lease holds unrenewed: after that the
    /// others mark its open trials interrupted.
    #[arg(long, default_value_t = 10.0, requires = "replica")]
    lease_seconds: f64,
}

impl OrchestratorArgs {
    /// `--replica` and its address, checked.
    fn replica(&self, bound: SocketAddr) -> Result<Option<ReplicaConfig>> {
        let Some(name) = &self.replica else {
            return Ok(None);
        };
        if !tandem_orchestrator::valid_name(name) {
            bail!("--replica {name:?}: use 1 to 63 lowercase letters, digits and `-`");
        }
        if !(self.lease_seconds.is_finite() && self.lease_seconds >= 0.5) {
            bail!("--lease-seconds {}: at least 0.5", self.lease_seconds);
        }
        let scheme = if self.access.guard.tls.tls_cert.is_some() {
            "https"
        } else {
            "http"
        };
        let advertise = match &self.advertise {
            Some(a) => a.clone(),
            None if bound.ip().is_unspecified() => bail!(
                "--replica on {bound}: give --advertise, the address the other orchestrators reach this one at"
            ),
            None => format!("{scheme}://{bound}"),
        };
        Ok(Some(ReplicaConfig {
            name: name.clone(),
            advertise,
            lease: Duration::from_secs_f64(self.lease_seconds),
        }))
    }
}

/// The orchestrator and datastore services alone.
pub async fn orchestrator(args: &OrchestratorArgs) -> Result<()> {
    let listener = listen(args.listen).await?;
    let guard = args.access.guard.guard(listener.local_addr()?, None)?;
    let bearer = args.access.token.bearer()?;
    let replica = args.replica(listener.local_addr()?)?;
    let peer = |addr: &Option<String>| addr.as_deref().map(|a| channel(a, &bearer)).transpose();
    let part = OrchestratorPart::new(
        &args.datastore,
        peer(&args.agent)?,
        peer(&args.encoder)?,
        peer(&args.registry)?,
        &args.cache,
        None,
        replica,
    )
    .await?;
    let metrics = args.metrics.start().await?;
    let stop = shutdown_signal();
    println!(
        "tandem orchestrator: on {}{metrics}",
        listener.local_addr()?
    );
    Stack {
        orchestrator: Some(part),
        guard,
        tls: args.access.guard.tls.server()?,
        ..Stack::default()
    }
    .serve(listener, stop)
    .await
}

/// Arguments of `tandem agent` and `tandem encoder`.
#[derive(Debug, Args)]
pub struct ModelServiceArgs {
    /// Listen address (unless the process is handed a socket: systemd
    /// socket activation, `LISTEN_FDS`).
    #[arg(long, default_value = "127.0.0.1:50052")]
    listen: SocketAddr,
    /// The model registry.
    #[arg(long, env = "TANDEM_REGISTRY")]
    registry: String,
    /// The model name to follow (default: `shared` for the agent, `cvae`
    /// for the encoder).
    #[arg(long)]
    model: Option<String>,
    /// Cache directory for fetched models.
    #[arg(long, default_value = "tandem-cache")]
    cache: PathBuf,
    #[command(flatten)]
    access: ServiceAccess,
    #[command(flatten)]
    metrics: MetricsArg,
}

/// Which model service to run alone.
#[derive(Debug, Clone, Copy)]
pub enum ModelService {
    /// The agent (default model `shared`).
    Agent,
    /// The encoder (default model `cvae`).
    Encoder,
}

/// The agent or the encoder alone, on `--listen`, until a signal.
pub async fn model_service_alone(args: &ModelServiceArgs, which: ModelService) -> Result<()> {
    let listener = listen(args.listen).await?;
    let registry = channel(&args.registry, &args.access.token.bearer()?)?;
    let mut stack = Stack {
        guard: args.access.guard.guard(listener.local_addr()?, None)?,
        tls: args.access.guard.tls.server()?,
        ..Stack::default()
    };
    let what = match which {
        ModelService::Agent => {
            stack.agent = Some(agent(registry, args.model("shared"), &args.cache, None)?);
            "agent"
        }
        ModelService::Encoder => {
            stack.encoder = Some(encoder(registry, args.model("cvae"), &args.cache, None)?);
            "encoder"
        }
    };
    let metrics = args.metrics.start().await?;
    let stop = shutdown_signal();
    println!("tandem {what}: on {}{metrics}", listener.local_addr()?);
    stack.serve(listener, stop).await
}

impl ModelServiceArgs {
    /// `--model`, or the service's default name.
    fn model<'a>(&'a self, default: &'a str) -> &'a str {
        self.model.as_deref().unwrap_or(default)
    }
}
