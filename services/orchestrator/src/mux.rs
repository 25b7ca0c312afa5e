//! One long-lived bidirectional stream to a peer, shared by every trial.
//!
//! A unary call per hop per step costs a loopback round trip each (≈ 145 µs
//! here) and caps throughput; a stream costs one HTTP/2 frame each way and
//! lets the peer answer every request waiting at once as one batch. Trials
//! call [`Mux::call`] concurrently; a driver task tags each request with an
//! id, writes it to the stream, and routes each response back by its id. When
//! the stream fails, calls in flight get the failure and the next call opens
//! a fresh stream.

use std::collections::HashMap;
use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

use tandem_proto::v1::{DecideRequest, DecideResponse, EncodeRequest, EncodeResponse};
use tokio::sync::{mpsc, oneshot};
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Code, Status, Streaming};

use crate::peers::PeerError;

/// A message with the id a stream matches answers by.
pub trait Tagged: Send + 'static {
    /// The id.
    fn id(&self) -> u64;
    /// Sets the id.
    fn set_id(&mut self, id: u64);
}

macro_rules! tagged {
    ($($t:ty),*) => {$(
        impl Tagged for $t {
            fn id(&self) -> u64 {
                self.id
            }
            fn set_id(&mut self, id: u64) {
                self.id = id;
            }
        }
    )*};
}
tagged!(DecideRequest, DecideResponse, EncodeRequest, EncodeResponse);

/// Opens the stream: given the outgoing requests, the incoming responses.
pub type Opener<Req, Resp> = Box<
    dyn Fn(
            ReceiverStream<Req>,
        ) -> Pin<Box<dyn Future<Output = Result<Streaming<Resp>, Status>> + Send>>
        + Send
        + Sync,
>;

type Reply<Resp> = oneshot::Sender<Result<Resp, PeerError>>;

/// How long one call may wait for its answer.
pub const CALL_TIMEOUT: Duration = Duration::from_secs(10);

/// Outgoing requests buffered per stream.
const QUEUE: usize = 4096;

/// A handle to the shared stream; cheap to clone.
#[derive(Debug)]
pub struct Mux<Req, Resp> {
    calls: mpsc::Sender<(Req, Reply<Resp>)>,
    peer: &'static str,
}

impl<Req, Resp> Clone for Mux<Req, Resp> {
    fn clone(&self) -> Self {
        Self {
            calls: self.calls.clone(),
            peer: self.peer,
        }
    }
}

impl<Req: Tagged, Resp: Tagged> Mux<Req, Resp> {
    /// Starts the driver; the stream opens at the first call. `peer` names
    /// the service in errors.
    pub fn new(peer: &'static str, open: Opener<Req, Resp>) -> Self {
        let (calls, rx) = mpsc::channel(QUEUE);
        tokio::spawn(drive(rx, open, peer));
        Self { calls, peer }
    }

    /// Sends `request` and waits for its answer.
    ///
    /// # Errors
    /// [`PeerError::Stream`] when the stream cannot be opened or broke,
    /// with the peer's status ([`PeerError::Refused`] if it refused this
    /// orchestrator); [`PeerError::Timeout`] after [`CALL_TIMEOUT`].
    pub async fn call(&self, request: Req) -> Result<Resp, PeerError> {
        let (reply, answer) = oneshot::channel();
        self.calls
            .send((request, reply))
            .await
            .map_err(|_| PeerError::Stream(format!("the {} stream is closed", self.peer)))?;
        match tokio::time::timeout(CALL_TIMEOUT, answer).await {
            Ok(Ok(result)) => result,
            Ok(Err(_)) => Err(PeerError::Stream(format!(
                "the {} stream ended before answering",
                self.peer
            ))),
            Err(_) => Err(PeerError::Timeout {
                peer: self.peer,
                within: CALL_TIMEOUT,
            }),
        }
    }
}

/// A failed stream: one the caller may retry on a fresh stream, except a
/// refusal of this orchestrator (no or a wrong token), which no retry mends.
fn peer_failed(peer: &str, status: &Status) -> PeerError {
    let message = format!("{peer}: {}", status.message());
    match status.code() {
        code @ (Code::Unauthenticated | Code::PermissionDenied) => {
            PeerError::Refused { code, message }
        }
        _ => PeerError::Stream(message),
    }
}

async fn drive<Req: Tagged, Resp: Tagged>(
    mut calls: mpsc::Receiver<(Req, Reply<Resp>)>,
    open: Opener<Req, Resp>,
    peer: &'static str,
) {
    let mut next_id = 0u64;
    // Each pass of the outer loop is one stream; it opens on demand.
    while let Some(first) = calls.recv().await {
        let (out, outgoing) = mpsc::channel(QUEUE);
        let mut incoming = match open(ReceiverStream::new(outgoing)).await {
            Ok(incoming) => incoming,
            Err(status) => {
                tracing::warn!(peer, %status, "cannot open the stream");
                let _ = first.1.send(Err(peer_failed(peer, &status)));
                continue;
            }
        };
        let mut pending: HashMap<u64, Reply<Resp>> = HashMap::new();
        let mut queued = Some(first);
        let failure = loop {
            if let Some((mut request, reply)) = queued.take() {
                next_id += 1;
                request.set_id(next_id);
                pending.insert(next_id, reply);
                if out.send(request).await.is_err() {
                    break PeerError::Stream(format!("the {peer} stream closed"));
                }
            }
            tokio::select! {
                call = calls.recv() => match call {
                    Some(call) => queued = Some(call),
                    None => return,
                },
                answer = incoming.message() => match answer {
                    Ok(Some(answer)) => {
                        if let Some(reply) = pending.remove(&answer.id()) {
                            let _ = reply.send(Ok(answer));
                        }
                    }
                    Ok(None) => break PeerError::Stream(format!("the {peer} closed the stream")),
                    Err(status) => break peer_failed(peer, &status),
                },
            }
        };
        // With nothing in flight no call lost anything (a peer that is
        // going away, as at shutdown): the next call opens a fresh stream,
        // and warns if it cannot.
        if pending.is_empty() {
            tracing::debug!(peer, error = %failure, "stream ended with no call in flight");
        } else {
            tracing::warn!(peer, error = %failure, in_flight = pending.len(), "stream failed");
        }
        for (_, reply) in pending.drain() {
            let _ = reply.send(Err(failure.clone()));
        }
    }
}
