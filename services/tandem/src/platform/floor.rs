//! The floor of `tandem bench platform --floor`: what tonic alone does on
//! this machine, measured in the benchmark's own process just before the
//! platform, so each platform figure can also be read as a ratio to it — a
//! number that survives a change of machine, where the absolute figures of
//! a shared 2-core VM vary by a fifth from one day to the next.
//!
//! The echo server (`tandem.bench.v1.Echo`) answers each message with
//! itself and does nothing else: plain tonic, TCP_NODELAY as every Tandem
//! server sets it, on a runtime of its own (as `tandem up` has its own
//! process). The client side is the benchmark's own, the same channel type
//! the platform's figures are measured through, so a ratio isolates what
//! the platform's server does beyond answering.

use std::pin::Pin;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use serde::Serialize;
use tandem_proto::bench::Ping;
use tandem_proto::bench::echo_client::EchoClient;
use tandem_proto::bench::echo_server::{Echo, EchoServer};
use tandem_serving::auth::{AuthChannel, Bearer};
use tokio::sync::{mpsc, oneshot};
use tokio_stream::wrappers::ReceiverStream;
use tokio_stream::{Stream, StreamExt};
use tonic::{Request, Response, Status, Streaming};

use super::latency::{Percentiles, percentiles};

/// The floor's figures.
#[derive(Debug, Clone, Serialize)]
pub(super) struct Floor {
    /// Unary echo calls answered per second, `concurrent` callers at a
    /// time on one channel (as the throughput run's trials share one).
    pub(super) unary_calls_per_s: f64,
    /// One message's round trip on one long-lived bidirectional stream.
    pub(super) ping_pong: Percentiles,
}

/// A platform run's figures as multiples of the floor.
#[derive(Debug, Serialize)]
pub(super) struct Ratios {
    /// Recorded steps per second over the floor's unary calls per second
    /// (target ≥ 1.5: a step is one call's worth of work or less).
    pub(super) throughput: f64,
    /// The client-actor step's p50 over the ping-pong's p50 (target ≤ 2).
    pub(super) client_step_p50: f64,
    /// The same at p99.
    pub(super) client_step_p99: f64,
}

impl Ratios {
    pub(super) fn of(floor: &Floor, throughput: f64, client_step: &Percentiles) -> Self {
        Self {
            throughput: throughput / floor.unary_calls_per_s,
            client_step_p50: client_step.p50_us / floor.ping_pong.p50_us,
            client_step_p99: client_step.p99_us / floor.ping_pong.p99_us,
        }
    }
}

/// The echo: every message answered with itself.
struct Echoer;

#[tonic::async_trait]
impl Echo for Echoer {
    async fn unary(&self, request: Request<Ping>) -> Result<Response<Ping>, Status> {
        Ok(Response::new(request.into_inner()))
    }

    type PingPongStream = Pin<Box<dyn Stream<Item = Result<Ping, Status>> + Send>>;

    async fn ping_pong(
        &self,
        request: Request<Streaming<Ping>>,
    ) -> Result<Response<Self::PingPongStream>, Status> {
        Ok(Response::new(Box::pin(request.into_inner())))
    }
}

/// The echo server on a free loopback port, on a runtime and thread of its
/// own; it stops when the sender is dropped or sent to.
fn start_echo() -> Result<(String, oneshot::Sender<()>, std::thread::JoinHandle<()>)> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").context("a loopback port")?;
    let addr = listener.local_addr()?.to_string();
    listener.set_nonblocking(true)?;
    let (stop, stopped) = oneshot::channel::<()>();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("the echo's runtime")?;
    let listener = {
        let _in_runtime = runtime.enter();
        tokio::net::TcpListener::from_std(listener)?
    };
    let thread = std::thread::spawn(move || {
        runtime.block_on(async move {
            let incoming =
                tonic::transport::server::TcpIncoming::from(listener).with_nodelay(Some(true));
            if let Err(e) = tonic::transport::Server::builder()
                .tcp_nodelay(true)
                .add_service(EchoServer::new(Echoer))
                .serve_with_incoming_shutdown(incoming, async {
                    let _ = stopped.await;
                })
                .await
            {
                tracing::error!("the floor's echo server stopped: {e}");
            }
        });
    });
    Ok((addr, stop, thread))
}

/// Measures the floor: `concurrent` callers of the unary echo for
/// `seconds`, then `round_trips` pings on one stream.
pub(super) async fn measure(concurrent: usize, seconds: f64, round_trips: usize) -> Result<Floor> {
    let (addr, stop, thread) = start_echo()?;
    let ch = tandem_serve::channel(&addr, &Bearer::default())?;
    // Open the connection and warm both paths before the clock starts.
    unary_rate(&ch, concurrent, 0.5).await?;
    ping_pong(&ch, 200).await?;
    let unary_calls_per_s = unary_rate(&ch, concurrent, seconds).await?;
    let ping_pong = percentiles(ping_pong(&ch, round_trips).await?);
    let _ = stop.send(());
    thread
        .join()
        .map_err(|_| anyhow::anyhow!("the echo server's thread panicked"))?;
    Ok(Floor {
        unary_calls_per_s,
        ping_pong,
    })
}

/// Unary echo calls per second, `concurrent` callers for `seconds`.
async fn unary_rate(ch: &AuthChannel, concurrent: usize, seconds: f64) -> Result<f64> {
    let began = Instant::now();
    let deadline = began + Duration::from_secs_f64(seconds);
    let callers = (0..concurrent).map(|w| {
        let mut client = EchoClient::new(ch.clone());
        tokio::spawn(async move {
            let mut calls = 0u64;
            while Instant::now() < deadline {
                let ping = Ping {
                    seq: calls,
                    action: w as i32,
                };
                client.unary(ping).await?;
                calls += 1;
            }
            Ok::<_, Status>(calls)
        })
    });
    let mut calls = 0;
    for caller in callers.collect::<Vec<_>>() {
        calls += caller.await??;
    }
    Ok(calls as f64 / began.elapsed().as_secs_f64())
}

/// Each ping's round trip (µs) on one stream, one ping in flight at a time.
async fn ping_pong(ch: &AuthChannel, n: usize) -> Result<Vec<f64>> {
    let (tx, rx) = mpsc::channel(1);
    let mut pongs = EchoClient::new(ch.clone())
        .ping_pong(ReceiverStream::new(rx))
        .await?
        .into_inner();
    let mut times = Vec::with_capacity(n);
    for seq in 0..n as u64 {
        let sent = Instant::now();
        tx.send(Ping { seq, action: 1 }).await?;
        let pong = pongs.next().await.context("the echo ended its stream")??;
        anyhow::ensure!(pong.seq == seq, "echo out of order");
        times.push(sent.elapsed().as_secs_f64() * 1e6);
    }
    Ok(times)
}
