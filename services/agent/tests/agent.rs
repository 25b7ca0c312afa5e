//! The agent service on a loopback port, following a real registry server:
//! decisions, batching on a stream, bad requests, hot-swap, health.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use rand::SeedableRng;
use tandem_agent::{AgentService, ModelSlot, RegistrySource, serve};
use tandem_env::{GridConfig, GridWorld, Layout, write_features};
use tandem_models::{ActorCritic, ActorCriticSpec, Features, Policy, save_policy};
use tandem_proto::action_index;
use tandem_proto::v1::agent_client::AgentClient;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::{DecideRequest, InfoRequest, PrepareRequest};
use tandem_registry::{GoLive, Registry, RegistryService, follow_into, publish};
use tandem_serving::auth::{Bearer, connect};
use tempfile::TempDir;
use tokio::net::TcpListener;
use tokio_stream::StreamExt;
use tonic::Code;
use tonic::transport::Endpoint;

fn asset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../models/assets")
        .join(name)
}

async fn info_version(agent: &mut AgentClient<tonic::transport::Channel>) -> Option<String> {
    agent
        .info(InfoRequest {})
        .await
        .ok()
        .map(|i| i.into_inner().version)
}

/// Waits until the agent serves `version` (30 s at most: a publication
/// reaches it in milliseconds, but the test may share two busy cores).
async fn wait_for(agent: &mut AgentClient<tonic::transport::Channel>, version: &str) {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(30);
    while tokio::time::Instant::now() < deadline {
        if info_version(agent).await.as_deref() == Some(version) {
            return;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    panic!("the agent never served {version}");
}

#[tokio::test]
async fn the_agent_decides_batches_and_hot_swaps_without_a_restart() {
    let root = TempDir::new().unwrap();
    // Registry server.
    let registry = Arc::new(Registry::open(&root.path().join("registry")).unwrap());
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let registry_addr = listener.local_addr().unwrap();
    let pending = std::future::pending();
    tokio::spawn(tandem_registry::serve(
        listener,
        RegistryService::new(registry, None),
        pending,
    ));
    let mut registry = ModelRegistryClient::new(
        connect(format!("http://{registry_addr}"), Bearer::default())
            .await
            .unwrap(),
    );
    // Agent server, following the registry.
    let slot = Arc::new(ModelSlot::default());
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let agent_addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let source = RegistrySource {
        client: registry.clone(),
        cache: root.path().join("pinned"),
    };
    tokio::spawn(serve(
        listener,
        AgentService::new(Arc::clone(&slot), Some(source)),
        async {
            let _ = stopped.await;
        },
    ));
    let mut agent = AgentClient::connect(format!("http://{agent_addr}"))
        .await
        .unwrap();
    let status = agent.info(InfoRequest {}).await.unwrap_err();
    assert_eq!(status.code(), Code::Unavailable, "no model yet: {status}");

    tokio::spawn(follow_into(
        registry.clone(),
        "pretrain".into(),
        root.path().join("cache"),
        Arc::clone(&slot),
        Policy::load,
    ));
    assert_eq!(
        publish(&mut registry, "pretrain", &asset("pretrain"), GoLive::No)
            .await
            .unwrap()
            .version,
        1
    );
    wait_for(&mut agent, "pretrain:1").await;

    // Decisions equal the policy's own greedy actions.
    let config = GridConfig::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let mut local = Policy::load(&asset("pretrain")).unwrap();
    let mut rows = Vec::new();
    for _ in 0..40 {
        let world = GridWorld::new(config, &Layout::sample(&config, &mut rng));
        let mut f = vec![0.0; 40];
        write_features(&world, &mut f);
        rows.push(f);
    }
    let unary = agent
        .decide(DecideRequest {
            id: 7,
            features: rows[0].clone(),
            ..DecideRequest::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(unary.id, 7);
    assert_eq!(
        i64::from(action_index(unary.action())),
        local.act(&rows[0]) as i64
    );
    assert_eq!(unary.log_probs.len(), 4);

    // A stream: many requests at once, one of them malformed; all answered
    // in order, the bad one with an error, and the stream stays open.
    let mut requests: Vec<DecideRequest> = rows
        .iter()
        .enumerate()
        .map(|(i, f)| DecideRequest {
            id: i as u64,
            features: f.clone(),
            ..DecideRequest::default()
        })
        .collect();
    requests.insert(
        5,
        DecideRequest {
            id: 999,
            features: vec![1.0; 3],
            ..DecideRequest::default()
        },
    );
    let (tx, rx) = tokio::sync::mpsc::channel(64);
    for r in requests.clone() {
        tx.send(r).await.unwrap();
    }
    let mut answers = agent
        .decide_stream(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    for r in &requests {
        let a = answers.next().await.unwrap().unwrap();
        assert_eq!(a.id, r.id);
        if r.id == 999 {
            assert!(a.error.contains("3 features"), "{a:?}");
        } else {
            assert!(a.error.is_empty());
            assert_eq!(
                i64::from(action_index(a.action())),
                local.act(&r.features) as i64
            );
            assert_eq!(a.model_version, "pretrain:1");
        }
    }
    let bad = agent
        .decide(DecideRequest {
            id: 1,
            features: vec![],
            ..DecideRequest::default()
        })
        .await
        .unwrap_err();
    assert_eq!(bad.code(), Code::InvalidArgument);

    // Publish another version: the running agent swaps to it.
    let other = TempDir::new().unwrap();
    let net = ActorCritic::new(
        ActorCriticSpec::paper(40),
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(99),
    );
    save_policy(
        other.path(),
        &net,
        Features::grid(config),
        serde_json::json!({}),
        Default::default(),
    )
    .unwrap();
    let v = publish(&mut registry, "pretrain", other.path(), GoLive::Forced)
        .await
        .unwrap();
    assert_eq!(v.version, 2);
    wait_for(&mut agent, "pretrain:2").await;
    tx.send(DecideRequest {
        id: 1000,
        features: rows[1].clone(),
        ..DecideRequest::default()
    })
    .await
    .unwrap();
    let a = answers.next().await.unwrap().unwrap();
    assert_eq!(
        (a.id, a.model_version.as_str()),
        (1000, "pretrain:2"),
        "the open stream uses the new version"
    );
    let mut new_local = Policy::load(other.path()).unwrap();
    assert_eq!(
        i64::from(action_index(a.action())),
        new_local.act(&rows[1]) as i64
    );

    // A trial can pin the old version: prepared, it is served beside the
    // current one, in the same batch.
    let unprepared = DecideRequest {
        id: 2000,
        features: rows[2].clone(),
        model_version: "pretrain:1".into(),
    };
    tx.send(unprepared.clone()).await.unwrap();
    let a = answers.next().await.unwrap().unwrap();
    assert!(a.error.contains("Prepare"), "{a:?}");
    let prepare = |version: &str| {
        let mut agent = agent.clone();
        let model_version = version.to_owned();
        async move { agent.prepare(PrepareRequest { model_version }).await }
    };
    let missing = prepare("pretrain:9").await.unwrap_err();
    assert_eq!(missing.code(), Code::NotFound, "{missing}");
    let bad_name = prepare("pretrain:x").await.unwrap_err();
    assert_eq!(bad_name.code(), Code::InvalidArgument, "{bad_name}");
    let info = prepare("pretrain:1").await.unwrap().into_inner();
    assert_eq!(info.version, "pretrain:1");
    tx.send(unprepared).await.unwrap();
    tx.send(DecideRequest {
        id: 2001,
        features: rows[2].clone(),
        ..DecideRequest::default()
    })
    .await
    .unwrap();
    let old = answers.next().await.unwrap().unwrap();
    let new = answers.next().await.unwrap().unwrap();
    assert_eq!((old.id, old.model_version.as_str()), (2000, "pretrain:1"));
    assert_eq!(
        i64::from(action_index(old.action())),
        local.act(&rows[2]) as i64
    );
    assert_eq!((new.id, new.model_version.as_str()), (2001, "pretrain:2"));

    // Health checking with the standard protocol.
    let channel = Endpoint::from_shared(format!("http://{agent_addr}"))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    let served = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: "tandem.v1.Agent".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        served.status(),
        tonic_health::pb::health_check_response::ServingStatus::Serving
    );
    let _ = stop.send(());
}
