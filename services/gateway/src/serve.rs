//! Serving a gateway on a listener, over HTTP or HTTPS.

use std::net::SocketAddr;

use axum::serve::ListenerExt;
use tandem_serving::tls::ServerTls;
use tokio::net::TcpListener;

use crate::gateway::Gateway;
use crate::https;

/// Serves the gateway on `listener` (HTTPS with `tls`) until `shutdown`
/// resolves; open WebSocket sessions then close (their trials keep their
/// human timeout).
///
/// # Errors
/// When the listener fails, or the certificate and key are no usable pair.
pub async fn serve(
    listener: TcpListener,
    gateway: Gateway,
    tls: Option<&ServerTls>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    if let Some(tls) = tls {
        return https::serve(listener, gateway, tls, shutdown).await;
    }
    let stop = gateway.stopping();
    // Each step is a few small WebSocket frames: send them at once.
    let listener = listener.tap_io(|tcp| {
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::debug!(error = %e, "cannot set TCP_NODELAY");
        }
    });
    // Each request knows its peer (the participant code throttle's key).
    let app = gateway
        .router()
        .into_make_service_with_connect_info::<SocketAddr>();
    axum::serve(listener, app)
        .with_graceful_shutdown(async move {
            shutdown.await;
            stop.cancel();
        })
        .await
}
