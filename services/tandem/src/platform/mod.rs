//! The platform's commands: `tandem up` (every service in one process),
//! each service alone, and the researcher's client commands.

mod bench;
mod client;
mod serve;
mod stack;

use anyhow::{Context, Result};
use clap::Subcommand;

pub use bench::PlatformBenchArgs;
pub use client::{DataCommand, JobCommand, ServerArg, TrialCommand};
pub use serve::{
    GatewayArgs, LocalPlatform, ModelServiceArgs, OrchestratorArgs, TrainerArgs, UpArgs,
};
pub use stack::channel;

/// The commands that need the async runtime.
#[derive(Debug)]
pub enum PlatformCommand {
    /// `tandem up`.
    Up(UpArgs),
    /// `tandem orchestrator`.
    Orchestrator(OrchestratorArgs),
    /// `tandem agent`.
    Agent(ModelServiceArgs),
    /// `tandem encoder`.
    Encoder(ModelServiceArgs),
    /// `tandem trainer`.
    Trainer(TrainerArgs),
    /// `tandem gateway`.
    Gateway(GatewayArgs),
    /// `tandem trial …`.
    Trial(TrialCommand, ServerArg),
    /// `tandem data …`.
    Data(DataCommand, ServerArg),
    /// `tandem job …`.
    Job(JobCommand, ServerArg),
    /// `tandem model list`.
    Models(String, ServerArg),
    /// `tandem bench platform`.
    Bench(PlatformBenchArgs),
}

/// `tandem model …`.
#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// List the registry's model versions.
    List {
        /// Only this name.
        #[arg(long, default_value = "")]
        name: String,
    },
}

/// Runs a platform command on a multi-threaded runtime.
pub fn run(command: PlatformCommand) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    runtime.block_on(async move {
        let server = match &command {
            PlatformCommand::Trial(_, s)
            | PlatformCommand::Data(_, s)
            | PlatformCommand::Job(_, s)
            | PlatformCommand::Models(_, s) => Some(s.address().to_owned()),
            _ => None,
        };
        let result = match command {
            PlatformCommand::Up(a) => serve::up(&a).await,
            PlatformCommand::Orchestrator(a) => serve::orchestrator(&a).await,
            PlatformCommand::Agent(a) => serve::agent_alone(&a).await,
            PlatformCommand::Encoder(a) => serve::encoder_alone(&a).await,
            PlatformCommand::Trainer(a) => serve::trainer_alone(&a).await,
            PlatformCommand::Gateway(a) => serve::gateway_alone(&a).await,
            PlatformCommand::Trial(c, s) => client::trial(&c, &s).await,
            PlatformCommand::Data(c, s) => client::data(&c, &s).await,
            PlatformCommand::Job(c, s) => client::job(&c, &s).await,
            PlatformCommand::Models(name, s) => client::models(&name, &s).await,
            PlatformCommand::Bench(a) => bench::run(&a).await,
        };
        result.map_err(|e| match (e.downcast_ref::<tonic::Status>(), server) {
            (Some(status), Some(server)) if status.code() == tonic::Code::Unavailable => {
                anyhow::anyhow!(
                    "cannot reach Tandem at {server} (is `tandem up` running?): {}",
                    status.message()
                )
            }
            (Some(status), _) => anyhow::anyhow!("{:?}: {}", status.code(), status.message()),
            (None, _) => e,
        })
    })
}
