//! The serving half of Tandem: every service but the trainer — orchestrator
//! and datastore, agent, encoder, model registry, the operator web UI — and
//! the researcher's client commands, in a crate that does not link libtorch.
//!
//! `tandem-serve` (this crate's binary) is what a serving machine runs; the
//! full `tandem` CLI adds the trainer, `tandem up` and the training tools on
//! top of the same [`Command`]s and [`Stack`].

mod access;
mod cli;
mod client;
pub mod config;
mod listen;
mod metrics;
mod serve;
mod stack;
mod telemetry;

use anyhow::{Context, Result};
use clap::Subcommand;

pub use access::{ClientTlsArgs, GuardArgs, ServiceAccess, TlsArgs, TokenArg, TokenCommand, token};
pub use cli::{GlobalArgs, exit_code};
pub use client::{DataCommand, JobCommand, ModelCommand, ServerArg, TrialCommand};
pub use config::{ConfigArg, ConfigCommand};
pub use listen::listen;
pub use metrics::MetricsArg;
pub use serve::{
    GatewayArgs, ModelService, ModelServiceArgs, OrchestratorArgs, WebArgs, stop_on_signal,
};
pub use stack::{
    Extra, OrchestratorPart, ReplicaConfig, Stack, agent, bind, cache_dir, channel, encoder,
    open_registry, own_channel, publish_shipped, shutdown_signal, trust,
};
pub use telemetry::init as init_tracing;

/// The commands both binaries have.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the orchestrator and datastore services alone.
    Orchestrator(OrchestratorArgs),
    /// Run the agent service alone.
    Agent(ModelServiceArgs),
    /// Run the encoder service alone.
    Encoder(ModelServiceArgs),
    /// Run the operator web UI (the human-actor gateway) alone.
    Gateway(GatewayArgs),
    /// Start, list, watch and stop trials.
    Trial {
        /// What to do.
        #[command(subcommand)]
        command: TrialCommand,
        /// Where the platform is.
        #[command(flatten)]
        server: ServerArg,
    },
    /// Recorded trials: list and export.
    Data {
        /// What to do.
        #[command(subcommand)]
        command: DataCommand,
        /// Where the platform is.
        #[command(flatten)]
        server: ServerArg,
    },
    /// Training jobs: start, watch, list, cancel.
    Job {
        /// What to do.
        #[command(subcommand)]
        command: JobCommand,
        /// Where the platform is.
        #[command(flatten)]
        server: ServerArg,
    },
    /// Studies: create one, make participant links, follow participants
    /// (`tandem data export --study` writes their data).
    Study {
        /// What to do.
        #[command(subcommand)]
        command: client::StudyCommand,
        /// Where the platform is.
        #[command(flatten)]
        server: ServerArg,
    },
    /// The model registry.
    Model {
        /// What to do.
        #[command(subcommand)]
        command: ModelCommand,
        /// Where the platform is.
        #[command(flatten)]
        server: ServerArg,
    },
    /// Bearer tokens of a token file (`--tokens` of the servers): add, list,
    /// remove.
    #[command(subcommand)]
    Token(TokenCommand),
}

impl Command {
    /// Runs the command on a multi-threaded runtime.
    ///
    /// # Errors
    /// The command's error; for a client command a platform that cannot be
    /// reached is said so, with the address.
    pub fn run(self) -> Result<()> {
        let server = match &self {
            Self::Trial { server, .. }
            | Self::Data { server, .. }
            | Self::Job { server, .. }
            | Self::Study { server, .. }
            | Self::Model { server, .. } => Some(server.address().to_owned()),
            _ => None,
        };
        block_on(server, async move {
            match self {
                Self::Orchestrator(a) => serve::orchestrator(&a).await,
                Self::Agent(a) => serve::model_service_alone(&a, ModelService::Agent).await,
                Self::Encoder(a) => serve::model_service_alone(&a, ModelService::Encoder).await,
                Self::Gateway(a) => serve::gateway_alone(&a).await,
                Self::Trial { command, server } => client::trial(&command, &server).await,
                Self::Data { command, server } => client::data(&command, &server).await,
                Self::Job { command, server } => client::job(&command, &server).await,
                Self::Study { command, server } => client::study(&command, &server).await,
                Self::Model { command, server } => client::model(&command, &server).await,
                Self::Token(command) => token(&command),
            }
        })
    }
}

/// Runs `work` on a multi-threaded runtime; a gRPC status in its error is
/// made readable (`server`: the address a client command talked to).
///
/// # Errors
/// `work`'s error, or the runtime's.
pub fn block_on(server: Option<String>, work: impl Future<Output = Result<()>>) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    // The address as it may be printed: `--server` can carry a password.
    let server = server.as_deref().map(tandem_serving::redact::redacted);
    runtime
        .block_on(work)
        .map_err(|e| match (e.downcast_ref::<tonic::Status>(), server) {
            (Some(status), Some(server)) if status.code() == tonic::Code::Unavailable => {
                anyhow::anyhow!(
                    "cannot reach Tandem at {server} (is `tandem up` running?): {}",
                    status.message()
                )
            }
            (Some(status), Some(server)) if status.code() == tonic::Code::Unauthenticated => {
                anyhow::anyhow!(
                    "Tandem at {server} refused the call: {} (give --token or TANDEM_TOKEN)",
                    status.message()
                )
            }
            (Some(status), _) => anyhow::anyhow!("{:?}: {}", status.code(), status.message()),
            (None, _) => e,
        })
}
