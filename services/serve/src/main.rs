//! `tandem-serve`: the serving services and the client commands, without
//! libtorch — what a machine that serves trials but does not train runs.

use std::process::ExitCode;

use clap::Parser;

/// Small messages allocated and freed on different threads: see `tandem`.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Tandem's serving services (orchestrator, agent, encoder, web UI) and
/// client commands; `tandem` adds the trainer and `tandem up`.
#[derive(Debug, Parser)]
#[command(name = "tandem-serve", version, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: tandem_serve::Command,
    #[command(flatten)]
    tls: tandem_serve::ClientTlsArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tandem_serve::init_tracing();
    match cli.tls.install().and_then(|()| cli.command.run()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            tracing::debug!(error = ?err, "command failed");
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
