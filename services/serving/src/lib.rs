//! What every Tandem gRPC server shares: gRPC health and reflection over
//! `tandem.v1` (and health's own protos), serving on a listener until a
//! shutdown (every call checked by [`auth`]'s guard), and long-lived
//! request streams answered in batches. Kept out of
//! `tandem-proto`, which is the wire and nothing else.

use std::pin::Pin;

use futures_util::{Stream, StreamExt};
use std::future::Future;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;

use tokio::net::TcpListener;
use tonic::service::{Routes, RoutesBuilder};
use tonic::{Status, Streaming};
// A service's health, not a call's `tonic::Status`.
use tonic_health::ServingStatus as Health;
use tonic_reflection::server::v1::{ServerReflection, ServerReflectionServer};

use tandem_proto::FILE_DESCRIPTOR_SET;

pub mod auth;
pub mod limits;
pub mod metrics;
pub mod pipe;
pub mod redact;
mod status;
pub mod tls;

pub use status::answer_status;

/// Most requests answered as one batch on a stream.
pub const MAX_BATCH: usize = 256;

/// A boxed response stream, as tonic's server-streaming methods return.
pub type BoxStream<T> = Pin<Box<dyn Stream<Item = Result<T, Status>> + Send + 'static>>;

fn reflection_builder() -> tonic_reflection::server::Builder<'static> {
    tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
}

/// Server reflection (`grpc.reflection.v1`) for `tandem.v1` and
/// `grpc.health.v1`, so stock tools (grpcurl, grpc_cli, Python's grpcio) can
/// list and call every service.
pub fn reflection() -> ServerReflectionServer<impl ServerReflection> {
    reflection_builder()
        .build_v1()
        .unwrap_or_else(|e| unreachable!("the descriptor sets are compiled in: {e}"))
}

/// The same under `grpc.reflection.v1alpha`, which many tools still ask for.
pub fn reflection_v1alpha() -> tonic_reflection::server::v1alpha::ServerReflectionServer<
    impl tonic_reflection::server::v1alpha::ServerReflection,
> {
    reflection_builder()
        .build_v1alpha()
        .unwrap_or_else(|e| unreachable!("the descriptor sets are compiled in: {e}"))
}

/// Answers a long-lived request stream in batches: every request already
/// waiting joins the batch (up to [`MAX_BATCH`]), `answer` returns one
/// response per request, in order. A transport error ends the stream with
/// that status; bad requests are for `answer` to report in its responses.
pub fn batched<Req, Resp, F>(incoming: Streaming<Req>, mut answer: F) -> BoxStream<Resp>
where
    Req: Send + 'static,
    Resp: Send + 'static,
    F: FnMut(&[Req]) -> Vec<Resp> + Send + 'static,
{
    let mut incoming = incoming.ready_chunks(MAX_BATCH);
    let (tx, rx) = mpsc::channel(MAX_BATCH);
    tokio::spawn(async move {
        while let Some(received) = incoming.next().await {
            let mut batch = Vec::with_capacity(received.len());
            for r in received {
                match r {
                    Ok(r) => batch.push(r),
                    Err(status) => {
                        let _ = tx.send(Err(status)).await;
                        return;
                    }
                }
            }
            for response in answer(&batch) {
                if tx.send(Ok(response)).await.is_err() {
                    return;
                }
            }
        }
    });
    Box::pin(ReceiverStream::new(rx))
}

/// A server's routes to start from: gRPC health, with each service named in
/// `serving` (e.g. `tandem.v1.Agent`) marked SERVING, and reflection.
pub async fn standard_routes(serving: &[&str]) -> RoutesBuilder {
    let (health, health_service) = tonic_health::server::health_reporter();
    for name in serving {
        health.set_service_status(*name, Health::Serving).await;
    }
    let mut routes = RoutesBuilder::default();
    routes
        .add_service(health_service)
        .add_service(reflection())
        .add_service(reflection_v1alpha());
    routes
}

/// Serves `routes` on `listener` (TCP_NODELAY), open to anyone, until
/// `shutdown` resolves.
///
/// # Errors
/// The transport's error if serving fails.
pub async fn serve(
    listener: TcpListener,
    routes: Routes,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), tonic::transport::Error> {
    serve_guarded(listener, routes, auth::Guard::open(), None, shutdown).await
}

/// [`serve`], with every call checked by `guard`, over TLS when `tls` is
/// given.
///
/// # Errors
/// The transport's error if serving fails (or the certificate and key are
/// not a usable pair).
pub async fn serve_guarded(
    listener: TcpListener,
    routes: Routes,
    guard: auth::Guard,
    tls: Option<tls::ServerTls>,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<(), tonic::transport::Error> {
    let mut server = tonic::transport::Server::builder();
    if let Some(tls) = tls {
        server = server.tls_config(tls.grpc())?;
    }
    server
        .tcp_nodelay(true)
        .layer(auth::GuardLayer(guard))
        .add_routes(routes)
        .serve_with_incoming_shutdown(
            tonic::transport::server::TcpIncoming::from(listener).with_nodelay(Some(true)),
            shutdown,
        )
        .await
}

/// A unary call answered by the batch path: the one response of
/// `answers`, or its `error` as a status when it carries one.
///
/// # Errors
/// The response's error, with its code ([`answer_status`]).
pub fn single<R>(
    answers: Vec<R>,
    error: impl Fn(&R) -> (&str, i32),
) -> Result<tonic::Response<R>, Status> {
    let response = answers
        .into_iter()
        .next()
        .unwrap_or_else(|| unreachable!("one answer per request"));
    match error(&response) {
        ("", _) => Ok(tonic::Response::new(response)),
        (message, code) => Err(answer_status(code, message)),
    }
}
