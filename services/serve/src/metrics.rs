//! `--metrics ADDR` of every server command: Prometheus' `/metrics` and
//! plaintext gRPC health on an address of its own.

use std::net::SocketAddr;

use anyhow::Result;
use clap::Args;

/// Where a server serves its Prometheus metrics, if anywhere.
#[derive(Debug, Clone, Default, Args)]
pub struct MetricsArg {
    /// Serve Prometheus metrics (`GET /metrics`) and plaintext gRPC health
    /// (for Kubernetes' probes) on this address, e.g. `0.0.0.0:9090`.
    #[arg(long = "metrics", env = "TANDEM_METRICS")]
    pub metrics: Option<SocketAddr>,
}

impl MetricsArg {
    /// Starts the endpoint if one is asked for; returns what the server's
    /// start-up line adds (` (metrics on http://ADDR/metrics)`, or nothing).
    ///
    /// # Errors
    /// The recorder's, or an address that cannot be bound.
    pub async fn start(&self) -> Result<String> {
        Ok(match self.metrics {
            Some(addr) => {
                let bound = tandem_serving::metrics::serve(addr, &[]).await?;
                format!(" (metrics on http://{bound}/metrics)")
            }
            None => String::new(),
        })
    }
}
