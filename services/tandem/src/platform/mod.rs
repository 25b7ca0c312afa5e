//! The platform commands that need the trainer: `tandem up`, `tandem
//! trainer`, `tandem bench platform`, `tandem bench soak` and `tandem bench
//! faults`; the serving and client commands come from `tandem-serve`.

mod bench;
mod faults;
mod floor;
mod latency;
mod scratch;
mod serve;
mod soak;

pub use bench::PlatformBenchArgs;
pub use faults::FaultsArgs;
pub use scratch::ScratchDatabase;
pub use serve::{App, AppConfig, TrainerArgs, UpArgs};
pub use soak::SoakArgs;

/// The commands of this crate that need the async runtime.
#[derive(Debug)]
pub enum PlatformCommand {
    /// `tandem up`.
    Up(UpArgs),
    /// `tandem trainer`.
    Trainer(TrainerArgs),
    /// `tandem bench platform`.
    Bench(PlatformBenchArgs),
    /// `tandem bench soak`.
    Soak(SoakArgs),
    /// `tandem bench faults`.
    Faults(FaultsArgs),
}

/// Runs a platform command on a multi-threaded runtime.
///
/// # Errors
/// The command's error.
pub fn run(command: PlatformCommand) -> anyhow::Result<()> {
    tandem_serve::block_on(None, async move {
        match command {
            PlatformCommand::Up(a) => serve::up(&a).await,
            PlatformCommand::Trainer(a) => serve::trainer_alone(&a).await,
            PlatformCommand::Bench(a) => bench::run(&a).await,
            PlatformCommand::Soak(a) => soak::run(&a).await,
            PlatformCommand::Faults(a) => faults::run(&a).await,
        }
    })
}
