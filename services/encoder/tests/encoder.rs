//! The encoder service on a loopback port, following a real registry server.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use tandem_encoder::{EncoderModel, EncoderSlot, serve};
use tandem_env::{Action, GridConfig, GridWorld, Layout, Observation};
use tandem_models::{Cvae, ErrorClass, WindowStep};
use tandem_proto::action_from_index;
use tandem_proto::v1::encoder_client::EncoderClient;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::{EncodeRequest, HistoryStep, InfoRequest};
use tandem_registry::{Approval, Publication, Registry, RegistryService, follow_into};
use tandem_serving::auth::{Bearer, connect};
use tempfile::TempDir;
use tokio::net::TcpListener;
use tokio_stream::StreamExt;
use tonic::Code;

fn asset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../models/assets")
        .join(name)
}

fn proto_state(obs: &Observation) -> tandem_proto::v1::Observation {
    tandem_proto::v1::Observation {
        sector: u32::from(obs.pos[0]),
        ring: u32::from(obs.pos[1]),
        payload: u32::from(obs.payload),
        s3: obs.s3.iter().map(|&v| i32::from(v)).collect(),
    }
}

#[tokio::test]
async fn the_encoder_matches_the_cvae_and_follows_the_registry() {
    let root = TempDir::new().unwrap();
    let registry = Arc::new(Registry::open(&root.path().join("registry")).unwrap());
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let registry_addr = listener.local_addr().unwrap();
    let pending = std::future::pending();
    tokio::spawn(tandem_registry::serve(
        listener,
        RegistryService::new(Arc::clone(&registry), None),
        pending,
    ));
    let client = ModelRegistryClient::new(
        connect(format!("http://{registry_addr}"), Bearer::default())
            .await
            .unwrap(),
    );
    let slot = Arc::new(EncoderSlot::default());
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(serve(listener, Arc::clone(&slot), std::future::pending()));
    let mut encoder = EncoderClient::connect(format!("http://{addr}"))
        .await
        .unwrap();
    assert_eq!(
        encoder.info(InfoRequest {}).await.unwrap_err().code(),
        Code::Unavailable
    );

    tokio::spawn(follow_into(
        client,
        "cvae".into(),
        root.path().join("cache"),
        Arc::clone(&slot),
        EncoderModel::load,
    ));
    registry
        .publish_dir("cvae", &asset("cvae"), Publication::default())
        .unwrap();
    wait_for(&mut encoder, "cvae:1").await;

    // Two steps of a trial: the service's z1 is the cVAE's own.
    let grid = GridConfig::default();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
    let mut world = GridWorld::new(grid, &Layout::sample(&grid, &mut rng));
    let first = Observation::of(&world);
    world.step(Action::Front).unwrap();
    let second = Observation::of(&world);
    let history = vec![
        HistoryStep {
            state: Some(proto_state(&first)),
            human_action: action_from_index(2).unwrap() as i32,
            surrogate_action: action_from_index(1).unwrap() as i32,
        },
        HistoryStep {
            state: Some(proto_state(&second)),
            human_action: action_from_index(-1).unwrap() as i32,
            surrogate_action: action_from_index(0).unwrap() as i32,
        },
    ];
    let z = encoder
        .encode(EncodeRequest {
            id: 3,
            history: history.clone(),
        })
        .await
        .unwrap()
        .into_inner();
    let (mut local, _) = Cvae::load(&asset("cvae"), &grid).unwrap();
    let features = |o: &Observation| {
        let mut f = vec![0.0; 40];
        o.write_features(&grid, &mut f);
        f
    };
    let want = local.encode(&[
        WindowStep {
            error: ErrorClass::of(Some(Action::Front), Action::Right),
            human: Some(Action::Front),
            features: features(&first),
        },
        WindowStep {
            error: ErrorClass::NoAction,
            human: None,
            features: features(&second),
        },
    ]);
    assert_eq!(z.z1, want.to_vec());
    assert_eq!(z.model_version, "cvae:1");
    let info = encoder.info(InfoRequest {}).await.unwrap().into_inner();
    assert_eq!(
        info.history_len, 2,
        "the shipped encoder reads the paper's n_h"
    );

    // A longer history is read from its last n_h steps, as a client that
    // kept more than this encoder's n_h sends it.
    let mut longer = vec![history[1].clone(), history[1].clone()];
    longer.extend(history.clone());
    let z_longer = encoder
        .encode(EncodeRequest {
            id: 5,
            history: longer,
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(z_longer.z1, want.to_vec());
    let too_long = encoder
        .encode(EncodeRequest {
            id: 6,
            history: vec![history[1].clone(); 65],
        })
        .await
        .unwrap_err();
    assert_eq!(too_long.code(), Code::InvalidArgument);
    assert!(
        too_long.message().contains("expected 1 to 64"),
        "{too_long:?}"
    );

    // A stream with a malformed request in the middle stays open.
    let requests = vec![
        EncodeRequest {
            id: 1,
            history: history.clone(),
        },
        EncodeRequest {
            id: 2,
            history: vec![],
        },
        EncodeRequest {
            id: 4,
            history: history[1..].to_vec(),
        },
    ];
    let mut answers = encoder
        .encode_stream(tokio_stream::iter(requests))
        .await
        .unwrap()
        .into_inner();
    let a = answers.next().await.unwrap().unwrap();
    assert_eq!((a.id, a.z1.len()), (1, 5));
    let b = answers.next().await.unwrap().unwrap();
    assert!(
        b.id == 2 && b.error.contains("history has 0 steps"),
        "{b:?}"
    );
    let c = answers.next().await.unwrap().unwrap();
    assert_eq!((c.id, c.z1.len()), (4, 5), "a single step is padded");
    let bad = encoder
        .encode(EncodeRequest {
            id: 9,
            history: vec![HistoryStep::default()],
        })
        .await
        .unwrap_err();
    assert_eq!(bad.code(), Code::InvalidArgument);

    // A new version is served once it goes live, without a restart.
    registry
        .publish_dir("cvae", &asset("cvae"), Publication::default())
        .unwrap();
    registry
        .promote("cvae", 2, "test", Approval::Forced)
        .unwrap();
    wait_for(&mut encoder, "cvae:2").await;
}

/// Waits until the encoder serves `version` (30 s at most: a publication
/// reaches it in milliseconds, but the test may share two busy cores).
async fn wait_for(encoder: &mut EncoderClient<tonic::transport::Channel>, version: &str) {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(30);
    while tokio::time::Instant::now() < deadline {
        let served = encoder.info(InfoRequest {}).await.ok();
        if served.is_some_and(|i| i.into_inner().version == version) {
            return;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    panic!("the encoder never served {version}");
}
