//! `tandem`: the command line of the Tandem shared-autonomy platform.
//!
//! `main` parses arguments, sets up tracing once, runs the command and turns
//! any error into a message on stderr and a non-zero exit.

use tandem::{env, platform, reproduce, train};

use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};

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
    #[command(flatten)]
    global: tandem_serve::GlobalArgs,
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
    /// Run the trainer and model registry alone.
    Trainer(platform::TrainerArgs),
    /// Benchmarks of the running platform.
    #[command(subcommand)]
    Bench(BenchCommand),
    #[command(flatten)]
    Serving(tandem_serve::Command),
    /// The config file (`--config`): what each command would run with.
    #[command(subcommand)]
    Config(tandem_serve::ConfigCommand),
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// Step latency, throughput and idle memory of `tandem up`, over gRPC.
    Platform(platform::PlatformBenchArgs),
    /// Many recorded trials for minutes, then an audit of the datastore:
    /// lost, duplicated and interrupted steps, memory over time, p99 step
    /// latency.
    Soak(platform::SoakArgs),
    /// Faults on a seeded schedule (orchestrators killed, paused and cut
    /// off from PostgreSQL, its backends terminated) while clients play,
    /// then a checker of the datastore against every client's log.
    Faults(platform::FaultsArgs),
}

fn main() -> ExitCode {
    let cli: Cli = tandem_serve::config::parse();
    tandem_serve::init_tracing();
    // `config print` reads no certificate: it shows where they would be.
    let trusted = match cli.command {
        Command::Config(_) => Ok(()),
        _ => cli.global.tls.install(),
    };
    tandem_serve::exit_code(trusted.and_then(|()| run(cli.command, &cli.global.config)))
}

/// Runs the command (`config` with the file `--config` names).
fn run(command: Command, config: &tandem_serve::ConfigArg) -> anyhow::Result<()> {
    match command {
        Command::Env(cmd) => env::run(cmd),
        Command::Train(cmd) => train::run(cmd),
        Command::Eval(args) => train::run_eval(&args),
        Command::Reproduce(args) => reproduce::run(&args),
        Command::Up(a) => platform::run(platform::PlatformCommand::Up(a)),
        Command::Trainer(a) => platform::run(platform::PlatformCommand::Trainer(a)),
        Command::Bench(BenchCommand::Platform(a)) => {
            platform::run(platform::PlatformCommand::Bench(a))
        }
        Command::Bench(BenchCommand::Soak(a)) => platform::run(platform::PlatformCommand::Soak(a)),
        Command::Bench(BenchCommand::Faults(a)) => {
            platform::run(platform::PlatformCommand::Faults(a))
        }
        Command::Serving(command) => command.run(),
        Command::Config(c) => tandem_serve::config::run(Cli::command(), &c, config.path()),
    }
}
