//! The researcher's commands, on the same gRPC API any client uses:
//! `tandem trial …`, `tandem data export`, `tandem job …`, `tandem model …`.
//! Output is for people; `--json` prints one JSON object per line instead.

mod data;
mod job;
mod model;
mod rows;
mod study;
mod trial;

use anyhow::Result;
use clap::Args;
use tandem_serving::auth::AuthChannel;

pub use data::{DataCommand, data};
pub use job::{JobCommand, job};
pub use model::{ModelCommand, model};
pub use study::{StudyCommand, study};
pub use trial::{TrialCommand, trial};

use crate::access::TokenArg;
use crate::stack::channel;

/// Where the platform is.
#[derive(Debug, Args)]
pub struct ServerArg {
    /// The Tandem gRPC address (`tandem up`'s, or the orchestrator's).
    #[arg(
        long,
        global = true,
        default_value = "127.0.0.1:50051",
        env = "TANDEM_SERVER"
    )]
    server: String,
    /// One JSON object per line instead of text.
    #[arg(long, global = true)]
    pub(crate) json: bool,
    #[command(flatten)]
    token: TokenArg,
}

impl ServerArg {
    pub(crate) fn channel(&self) -> Result<AuthChannel> {
        channel(&self.server, &self.token.bearer()?)
    }

    /// The address given.
    pub fn address(&self) -> &str {
        &self.server
    }
}
