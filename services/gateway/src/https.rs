//! The web UI over HTTPS (rustls, through axum-server): the same router,
//! WebSockets included, behind a TLS handshake.

use std::future::Future;
use std::io;

use axum_server::accept::Accept;
use axum_server::tls_rustls::{RustlsAcceptor, RustlsConfig};
use tandem_serving::tls::ServerTls;
use tokio::net::{TcpListener, TcpStream};

use crate::Gateway;

/// Sets TCP_NODELAY on each connection, as the plain server does (a step
/// is a few small WebSocket frames).
#[derive(Debug, Clone, Copy)]
struct NoDelay;

impl<S: Send + 'static> Accept<TcpStream, S> for NoDelay {
    type Stream = TcpStream;
    type Service = S;
    type Future = std::future::Ready<io::Result<(TcpStream, S)>>;

    fn accept(&self, stream: TcpStream, service: S) -> Self::Future {
        if let Err(e) = stream.set_nodelay(true) {
            tracing::debug!(error = %e, "cannot set TCP_NODELAY");
        }
        std::future::ready(Ok((stream, service)))
    }
}

/// [`crate::serve`] over TLS.
pub async fn serve(
    listener: TcpListener,
    gateway: Gateway,
    tls: &ServerTls,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> io::Result<()> {
    let config = RustlsConfig::from_pem(tls.cert_pem().to_vec(), tls.key_pem().to_vec()).await?;
    let handle = axum_server::Handle::new();
    let stop = gateway.stopping();
    let closing = handle.clone();
    tokio::spawn(async move {
        shutdown.await;
        stop.cancel();
        closing.graceful_shutdown(None);
    });
    let acceptor = RustlsAcceptor::new(config).acceptor(NoDelay);
    axum_server::from_tcp(listener.into_std()?)?
        .acceptor(acceptor)
        .handle(handle)
        .serve(
            gateway
                .router()
                .into_make_service_with_connect_info::<std::net::SocketAddr>(),
        )
        .await
}
