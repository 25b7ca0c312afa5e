//! Tracing, set up once for every command.
//!
//! Logs go to stderr so that a command's stdout stays machine-readable; the
//! filter comes from `RUST_LOG` (default `warn`).

use tracing_subscriber::EnvFilter;

/// Installs the global subscriber.
pub fn init() {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn"));
    // A second init (never done here) would fail; ignoring it keeps main simple.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}
