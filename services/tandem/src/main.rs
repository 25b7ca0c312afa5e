//! `tandem`: the command line of the Tandem shared-autonomy platform.
//!
//! `main` parses arguments, sets up tracing once, runs the command and turns
//! any error into a message on stderr and a non-zero exit.

mod env;
mod machine;
mod platform;
mod reproduce;
mod telemetry;
mod train;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Every service's messages are small and short-lived, allocated and freed
/// on different threads: mimalloc's thread-local pages cost a fraction of
/// glibc malloc's there (measured in `tandem bench platform`).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Tandem: human-in-the-loop shared autonomy for articulated machines.
#[derive(Debug, Parser)]
#[command(name = "tandem", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The grid world: sample layouts, trace and plan episodes, benchmark, play.
    #[command(subcommand)]
    Env(env::EnvCommand),
    /// Train the paper's stages: pretrain (I), ….
    #[command(subcommand)]
    Train(train::TrainCommand),
    /// Score a saved policy on sampled layouts against the exact planner.
    Eval(train::EvalArgs),
    /// Reproduce the paper: all four stages over several seeds through the
    /// platform, into a report with H1–H4's verdicts.
    Reproduce(reproduce::ReproduceArgs),
    /// Run every service in one process (SQLite datastore, shipped models).
    Up(platform::UpArgs),
    /// Run the orchestrator and datastore services alone.
    Orchestrator(platform::OrchestratorArgs),
    /// Run the agent service alone.
    Agent(platform::ModelServiceArgs),
    /// Run the encoder service alone.
    Encoder(platform::ModelServiceArgs),
    /// Run the trainer and model registry alone.
    Trainer(platform::TrainerArgs),
    /// Run the operator web UI (the human-actor gateway) alone.
    Gateway(platform::GatewayArgs),
    /// Start, list, watch and stop trials.
    Trial {
        #[command(subcommand)]
        command: platform::TrialCommand,
        #[command(flatten)]
        server: platform::ServerArg,
    },
    /// Recorded trials: list and export.
    Data {
        #[command(subcommand)]
        command: platform::DataCommand,
        #[command(flatten)]
        server: platform::ServerArg,
    },
    /// Training jobs: start, watch, list, cancel.
    Job {
        #[command(subcommand)]
        command: platform::JobCommand,
        #[command(flatten)]
        server: platform::ServerArg,
    },
    /// Benchmarks of the running platform.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// The model registry.
    Model {
        #[command(subcommand)]
        command: platform::ModelCommand,
        #[command(flatten)]
        server: platform::ServerArg,
    },
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// Step latency, throughput and idle memory of `tandem up`, over gRPC.
    Platform(platform::PlatformBenchArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    telemetry::init();
    let result = match cli.command {
        Command::Env(cmd) => env::run(cmd),
        Command::Train(cmd) => train::run(cmd),
        Command::Eval(args) => train::run_eval(&args),
        Command::Reproduce(args) => reproduce::run(&args),
        Command::Up(a) => platform::run(platform::PlatformCommand::Up(a)),
        Command::Orchestrator(a) => platform::run(platform::PlatformCommand::Orchestrator(a)),
        Command::Agent(a) => platform::run(platform::PlatformCommand::Agent(a)),
        Command::Encoder(a) => platform::run(platform::PlatformCommand::Encoder(a)),
        Command::Trainer(a) => platform::run(platform::PlatformCommand::Trainer(a)),
        Command::Gateway(a) => platform::run(platform::PlatformCommand::Gateway(a)),
        Command::Trial { command, server } => {
            platform::run(platform::PlatformCommand::Trial(command, server))
        }
        Command::Data { command, server } => {
            platform::run(platform::PlatformCommand::Data(command, server))
        }
        Command::Job { command, server } => {
            platform::run(platform::PlatformCommand::Job(command, server))
        }
        Command::Bench(BenchCommand::Platform(a)) => {
            platform::run(platform::PlatformCommand::Bench(a))
        }
        Command::Model {
            command: platform::ModelCommand::List { name },
            server,
        } => platform::run(platform::PlatformCommand::Models(name, server)),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            tracing::debug!(error = ?err, "command failed");
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
