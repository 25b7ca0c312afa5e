//! `tandem`: the command line of the Tandem shared-autonomy platform.
//!
//! `main` parses arguments, sets up tracing once, runs the command and turns
//! any error into a message on stderr and a non-zero exit.

mod env;
mod telemetry;
mod train;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    telemetry::init();
    let result = match cli.command {
        Command::Env(cmd) => env::run(cmd),
        Command::Train(cmd) => train::run(cmd),
        Command::Eval(args) => train::run_eval(&args),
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
