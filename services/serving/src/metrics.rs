//! Prometheus metrics: the recorder every service's counters, gauges and
//! histograms go to (through the `metrics` facade), and the `/metrics`
//! endpoint a scraper reads it from, on an address of its own beside the
//! gRPC port (as Prometheus' Kubernetes discovery expects).
//!
//! The same plaintext port answers `grpc.health.v1` (HTTP/2 without TLS):
//! Kubernetes' native gRPC probes cannot speak TLS, and the service port
//! may. It carries no data and needs no token.
//!
//! The names a service records are listed in docs/deployment.md ("Beyond one
//! machine"); each is `tandem_…`, in seconds where it is a time.

use std::net::SocketAddr;
use std::sync::{Mutex, PoisonError};
use std::time::Duration;

use axum::http::header;
use axum::routing::get;
use metrics_exporter_prometheus::{BuildError, Matcher, PrometheusBuilder, PrometheusHandle};
use tokio::net::TcpListener;
use tonic::service::Routes;
// A service's health, not a call's `tonic::Status`.
use tonic_health::ServingStatus as Health;

/// Step-hop and write latencies: from 50 µs (an in-process forward pass) to
/// 10 s (a peer that times out).
const SECONDS: &[f64] = &[
    0.000_05, 0.000_1, 0.000_25, 0.000_5, 0.001, 0.002_5, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5,
    1.0, 2.5, 10.0,
];

/// Batch sizes of the agent and the encoder, up to the most one batch holds.
const BATCHES: &[f64] = &[1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0];

/// Errors installing the recorder or binding its listener.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    /// The exporter refused its configuration.
    #[error("metrics exporter: {0}")]
    Build(#[from] BuildError),
    /// The listen address could not be bound.
    #[error("cannot listen for /metrics on {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
}

static HANDLE: Mutex<Option<&'static PrometheusHandle>> = Mutex::new(None);

/// The process's Prometheus recorder, installed on first use: every
/// service of the process records into it.
///
/// # Errors
/// The exporter's, if another recorder was installed first.
pub fn recorder() -> Result<&'static PrometheusHandle, MetricsError> {
    let mut slot = HANDLE.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(handle) = *slot {
        return Ok(handle);
    }
    let handle = PrometheusBuilder::new()
        .set_buckets_for_metric(Matcher::Suffix("_seconds".to_owned()), SECONDS)?
        .set_buckets_for_metric(Matcher::Suffix("_batch_size".to_owned()), BATCHES)?
        .install_recorder()?;
    // One recorder for the process's life, as the facade's global is.
    let handle: &'static PrometheusHandle = Box::leak(Box::new(handle));
    *slot = Some(handle);
    Ok(handle)
}

/// Serves `GET /metrics` (Prometheus text format) and gRPC health (SERVING
/// for the whole server and each of `serving`, e.g. `tandem.v1.Agent`) on
/// `addr` until the process ends; returns the address bound (for port 0).
///
/// # Errors
/// The recorder's, or the bind's.
pub async fn serve(addr: SocketAddr, serving: &[&str]) -> Result<SocketAddr, MetricsError> {
    let handle = recorder()?;
    let listener = TcpListener::bind(addr)
        .await
        .map_err(|source| MetricsError::Bind { addr, source })?;
    let bound = listener
        .local_addr()
        .map_err(|source| MetricsError::Bind { addr, source })?;
    let (health, health_service) = tonic_health::server::health_reporter();
    for name in serving {
        health.set_service_status(*name, Health::Serving).await;
    }
    let app = Routes::new(health_service).into_axum_router().route(
        "/metrics",
        get(move || async move {
            (
                [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
                handle.render(),
            )
        }),
    );
    // The exporter's housekeeping (draining histogram buckets between
    // scrapes), which an installed recorder leaves to its owner.
    tokio::spawn(async move {
        let mut every = tokio::time::interval(Duration::from_secs(5));
        loop {
            every.tick().await;
            handle.run_upkeep();
        }
    });
    tokio::spawn(async move {
        if let Err(e) = axum::serve(listener, app).await {
            tracing::error!(error = %e, "the /metrics endpoint stopped");
        }
    });
    Ok(bound)
}
