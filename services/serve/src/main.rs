//! `tandem-serve`: the serving services and the client commands, without
//! libtorch — what a machine that serves trials but does not train runs.

use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};

/// Small messages allocated and freed on different threads: see `tandem`.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Tandem's serving services (orchestrator, agent, encoder, web UI) and
/// client commands; `tandem` adds the trainer and `tandem up`.
#[derive(Debug, Parser)]
#[command(name = "tandem-serve", version, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    global: tandem_serve::GlobalArgs,
}

#[derive(Debug, Subcommand)]
enum Command {
    #[command(flatten)]
    Serving(Box<tandem_serve::Command>),
    /// The config file (`--config`): what each command would run with.
    #[command(subcommand)]
    Config(tandem_serve::ConfigCommand),
}

fn main() -> ExitCode {
    let cli: Cli = tandem_serve::config::parse();
    tandem_serve::init_tracing();
    // `config print` reads no certificate: it shows where they would be.
    let result = match cli.command {
        Command::Config(c) => {
            tandem_serve::config::run(Cli::command(), &c, cli.global.config.path())
        }
        Command::Serving(command) => cli.global.tls.install().and_then(|()| command.run()),
    };
    tandem_serve::exit_code(result)
}
