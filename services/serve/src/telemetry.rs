//! Tracing, set up once for every command.
//!
//! Logs go to stderr so that a command's stdout stays machine-readable; the
//! filter comes from `RUST_LOG` (default `warn`). `TANDEM_LOG_FORMAT=json`
//! writes one JSON object a line instead, with the spans an event is in (a
//! trial's id, a step's number), as log collectors read them.

use tracing_subscriber::EnvFilter;

/// Installs the global subscriber.
pub fn init() {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn"));
    let json = std::env::var("TANDEM_LOG_FORMAT").is_ok_and(|f| f.eq_ignore_ascii_case("json"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    // A second init (never done here) would fail; ignoring it keeps main simple.
    let _ = if json {
        builder
            .json()
            .with_current_span(true)
            .with_span_list(true)
            .try_init()
    } else {
        builder.try_init()
    };
}
