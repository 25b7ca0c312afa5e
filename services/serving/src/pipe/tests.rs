//! Unit tests of `pipe`: real gRPC servers and clients, through memory.

use std::time::Duration;

use tandem_proto::v1::InfoRequest;
use tandem_proto::v1::agent_client::AgentClient;
use tokio_util::sync::CancellationToken;
use tonic::Code;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_client::HealthClient;

use super::*;
use crate::auth::{Bearer, Role, add_token, authed};
use crate::standard_routes;

/// A hang fails the test instead of stalling the run.
const LIMIT: Duration = Duration::from_secs(60);

/// A pipe's server task.
type Server = tokio::task::JoinHandle<Result<(), tonic::transport::Error>>;

/// A server on a fresh pipe, guarded by `guard`, serving health (the agent
/// marked SERVING) and reflection until `stop` is cancelled.
async fn served(guard: Guard, stop: &CancellationToken) -> (Pipe, Server) {
    let (pipe, incoming) = pipe();
    let routes = standard_routes(&["tandem.v1.Agent"]).await.routes();
    let until = stop.clone().cancelled_owned();
    (
        pipe,
        tokio::spawn(serve_pipe(incoming, routes, guard, until)),
    )
}

/// Stops the server and waits for it to end cleanly.
async fn stopped(stop: &CancellationToken, server: Server) {
    stop.cancel();
    tokio::time::timeout(LIMIT, server)
        .await
        .expect("the server does not stop")
        .unwrap()
        .unwrap();
}

#[tokio::test]
async fn calls_through_the_pipe_are_answered_and_guarded_as_on_the_network() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("tokens.json");
    let token = add_token(&file, "rex", Role::Researcher).unwrap();
    let stop = CancellationToken::new();
    let (pipe, server) = served(Guard::from_file(&file, &[]).unwrap(), &stop).await;
    tokio::time::timeout(LIMIT, async {
        let health = HealthClient::new(pipe.channel())
            .check(HealthCheckRequest {
                service: "tandem.v1.Agent".into(),
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(health.status, 1, "SERVING");
        // Without a token the guard refuses before any route is asked ...
        let anonymous = AgentClient::new(pipe.channel())
            .info(InfoRequest::default())
            .await
            .unwrap_err();
        assert_eq!(anonymous.code(), Code::Unauthenticated, "{anonymous:?}");
        // ... and with one the call gets through to the routes, which have
        // no agent here.
        let bearer = Bearer::new(Some(&token)).unwrap();
        let routed = AgentClient::new(authed(pipe.channel(), bearer))
            .info(InfoRequest::default())
            .await
            .unwrap_err();
        assert_eq!(routed.code(), Code::Unimplemented, "{routed:?}");
    })
    .await
    .expect("the calls through the pipe hang");
    stopped(&stop, server).await;
}

#[tokio::test]
async fn once_the_server_has_stopped_a_call_is_unavailable() {
    let stop = CancellationToken::new();
    let (pipe, server) = served(Guard::open(), &stop).await;
    stopped(&stop, server).await;
    let failed = tokio::time::timeout(
        LIMIT,
        HealthClient::new(pipe.channel()).check(HealthCheckRequest::default()),
    )
    .await
    .expect("a call to a stopped server hangs")
    .unwrap_err();
    assert_eq!(failed.code(), Code::Unavailable, "{failed:?}");
}
