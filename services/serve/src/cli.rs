//! What both binaries' command lines share around their commands: the
//! options every command takes, and how a command's result becomes the
//! process's exit.

use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use crate::{ClientTlsArgs, ConfigArg};

/// The options every command of `tandem` and `tandem-serve` takes.
#[derive(Debug, Args)]
pub struct GlobalArgs {
    /// The certificate authorities a client command trusts.
    #[command(flatten)]
    pub tls: ClientTlsArgs,
    /// The config file.
    #[command(flatten)]
    pub config: ConfigArg,
}

/// A command's end: success, or its error (with its causes) on stderr and a
/// failing exit.
pub fn exit_code(result: Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            tracing::debug!(error = ?err, "command failed");
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
