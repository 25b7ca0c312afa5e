//! gRPC between the services of one process through memory: the same
//! HTTP/2, the same guard and the same tokens as between machines, but the
//! bytes go through an in-process pipe instead of the kernel's loopback
//! TCP. `tandem up`'s orchestrator reaches its agent and encoder this way:
//! on loopback each of a step's frames cost a send and a receive in the
//! kernel (which, with the threads' wake-ups, took about a seventh of the
//! server's time under load).
//!
//! [`pipe`] makes both ends: a [`Pipe`], from which clients open
//! [`Channel`]s (each connection a fresh [`tokio::io::duplex`]), and the
//! [`PipeIncoming`] a server accepts those connections from
//! ([`serve_pipe`]).

use std::future::Future;
use std::io;
use std::pin::Pin;
use std::task::{Context, Poll};

use futures_util::future::{Ready, ready};
use hyper_util::rt::TokioIo;
use tokio::io::{AsyncRead, AsyncWrite, DuplexStream, ReadBuf};
use tokio::sync::mpsc;
use tokio_stream::wrappers::UnboundedReceiverStream;
use tonic::service::Routes;
use tonic::transport::server::Connected;
use tonic::transport::{Channel, Endpoint, Uri};

use crate::auth::{Guard, GuardLayer};

/// Bytes in flight each way on one connection before a writer waits: a
/// batch of a few hundred step messages.
const BUFFER: usize = 256 * 1024;

/// The client end: opens connections to the server that holds the
/// matching [`PipeIncoming`]. Cheap to clone.
#[derive(Debug, Clone)]
pub struct Pipe {
    connections: mpsc::UnboundedSender<DuplexStream>,
}

/// The server end: every connection a [`Pipe`] opens, as a server accepts
/// them.
#[derive(Debug)]
pub struct PipeIncoming(UnboundedReceiverStream<DuplexStream>);

/// A connected pair of ends.
pub fn pipe() -> (Pipe, PipeIncoming) {
    let (connections, accepted) = mpsc::unbounded_channel();
    (
        Pipe { connections },
        PipeIncoming(UnboundedReceiverStream::new(accepted)),
    )
}

impl Pipe {
    /// A lazily connecting channel through the pipe: its first call
    /// connects, and a call after the server has stopped fails as
    /// UNAVAILABLE, as a closed port would.
    pub fn channel(&self) -> Channel {
        Endpoint::from_static("http://tandem.in-process").connect_with_connector_lazy(self.clone())
    }
}

impl tower_service::Service<Uri> for Pipe {
    type Response = TokioIo<DuplexStream>;
    type Error = io::Error;
    type Future = Ready<Result<Self::Response, io::Error>>;

    fn poll_ready(&mut self, _: &mut Context<'_>) -> Poll<Result<(), io::Error>> {
        Poll::Ready(Ok(()))
    }

    fn call(&mut self, _: Uri) -> Self::Future {
        let (client, server) = tokio::io::duplex(BUFFER);
        ready(match self.connections.send(server) {
            Ok(()) => Ok(TokioIo::new(client)),
            Err(_) => Err(io::Error::new(
                io::ErrorKind::ConnectionRefused,
                "the in-process server has stopped",
            )),
        })
    }
}

/// One accepted connection, as tonic's server takes it.
#[derive(Debug)]
pub struct PipeConnection(DuplexStream);

impl Connected for PipeConnection {
    // No address: the caller is this process.
    type ConnectInfo = ();

    fn connect_info(&self) -> Self::ConnectInfo {}
}

impl AsyncRead for PipeConnection {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.0).poll_read(cx, buf)
    }
}

impl AsyncWrite for PipeConnection {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.0).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.0).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.0).poll_shutdown(cx)
    }
}

impl futures_util::Stream for PipeIncoming {
    type Item = io::Result<PipeConnection>;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        Pin::new(&mut self.0)
            .poll_next(cx)
            .map(|next| next.map(|stream| Ok(PipeConnection(stream))))
    }
}

/// Serves `routes` to the calls a [`Pipe`] makes, every call checked by
/// `guard` as on the network, until `shutdown` resolves. No TLS: the bytes
/// never leave the process.
///
/// # Errors
/// The transport's error if serving fails.
pub async fn serve_pipe(
    incoming: PipeIncoming,
    routes: Routes,
    guard: Guard,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), tonic::transport::Error> {
    tonic::transport::Server::builder()
        .layer(GuardLayer(guard))
        .add_routes(routes)
        .serve_with_incoming_shutdown(incoming, shutdown)
        .await
}

#[cfg(test)]
mod tests;
