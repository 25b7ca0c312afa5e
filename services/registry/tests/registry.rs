//! The model registry as a real gRPC server on a loopback port.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use tandem_models::Policy;
use tandem_proto::v1::model_chunk::Kind;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::{
    GetModelRequest, ListModelsRequest, ModelChunk, ModelHeader, ModelVersion, PromoteRequest,
    RollbackRequest, WatchVersionsRequest,
};
use tandem_registry::{CHUNK_BYTES, MAX_UPLOADS, Registry, checkpoint_chunks, publish, serve};
use tandem_serving::auth::{AuthChannel, Bearer, connect};
use tempfile::TempDir;
use tokio::net::TcpListener;
use tokio_stream::StreamExt;
use tonic::Code;

fn asset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../models/assets")
        .join(name)
}

/// Starts the service on 127.0.0.1:0; returns a client and the shutdown trigger.
async fn spawn(
    root: &std::path::Path,
) -> (
    ModelRegistryClient<AuthChannel>,
    tokio::sync::oneshot::Sender<()>,
) {
    let registry = Arc::new(Registry::open(root).unwrap());
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(serve(listener, registry, async {
        let _ = stopped.await;
    }));
    let client = ModelRegistryClient::new(
        connect(format!("http://{addr}"), Bearer::default())
            .await
            .unwrap(),
    );
    (client, stop)
}

/// The shipped checkpoint `dir` as a publication, in chunks of `split`.
fn chunks(name: &str, dir: &str, split: usize) -> Vec<ModelChunk> {
    checkpoint_chunks(name, &asset(dir), split).unwrap()
}

fn live_versions(versions: &[ModelVersion]) -> Vec<u32> {
    versions
        .iter()
        .filter(|v| v.live)
        .map(|v| v.version)
        .collect()
}

/// Issue 13, Found 8: a job's model went live at once. Now a later version
/// is a candidate until promoted; promotion and rollback move `NAME@live`,
/// the watchers (the serving services) hear each move, and the alias
/// survives a restart.
#[tokio::test]
async fn candidates_go_live_only_when_promoted_and_roll_back() {
    let root = TempDir::new().unwrap();
    let (mut client, stop) = spawn(root.path()).await;
    let publisher = client.clone();
    let publish_one = |promote: bool| {
        let mut c = publisher.clone();
        async move {
            publish(&mut c, "shared", &asset("shared"), promote)
                .await
                .unwrap()
        }
    };
    assert!(publish_one(false).await.live, "the first version goes live");
    let mut watch = client
        .watch_versions(WatchVersionsRequest {
            name: "shared".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(watch.next().await.unwrap().unwrap().version, 1);
    assert!(!publish_one(false).await.live, "version 2 is a candidate");
    assert!(!publish_one(false).await.live, "version 3 is a candidate");
    let lister = client.clone();
    let listed = || {
        let mut c = lister.clone();
        async move {
            c.list(ListModelsRequest {
                name: "shared".into(),
            })
            .await
            .unwrap()
            .into_inner()
            .versions
        }
    };
    assert_eq!(live_versions(&listed().await), [1]);
    // The listing says what a rollback would return to: nothing yet.
    let rollback_to = |versions: &[ModelVersion]| {
        versions
            .iter()
            .map(|v| (v.version, v.rollback_to))
            .filter(|&(_, to)| to > 0)
            .collect::<Vec<_>>()
    };
    assert!(rollback_to(&listed().await).is_empty());

    let promoted = client
        .promote(PromoteRequest {
            name: "shared".into(),
            version: 3,
        })
        .await
        .unwrap()
        .into_inner();
    assert!(promoted.live && promoted.version == 3);
    assert_eq!(watch.next().await.unwrap().unwrap().version, 3);
    assert_eq!(live_versions(&listed().await), [3]);
    assert_eq!(rollback_to(&listed().await), [(3, 1)]);
    // Publishing with promote (an admin's upload) goes live at once.
    let v4 = publish_one(true).await;
    assert!(v4.live);
    assert_eq!(watch.next().await.unwrap().unwrap().version, 4);
    for back_to in [3, 1] {
        let live = client
            .rollback(RollbackRequest {
                name: "shared".into(),
            })
            .await
            .unwrap()
            .into_inner();
        assert_eq!(live.version, back_to);
        assert_eq!(watch.next().await.unwrap().unwrap().version, back_to);
    }
    let status = client
        .rollback(RollbackRequest {
            name: "shared".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::FailedPrecondition, "{status}");
    assert!(rollback_to(&listed().await).is_empty(), "back at the first");
    for (name, version) in [("shared", 9), ("shared", 0), ("nope", 1)] {
        let status = client
            .promote(PromoteRequest {
                name: name.into(),
                version,
            })
            .await
            .unwrap_err();
        assert_eq!(status.code(), Code::NotFound, "{name}:{version}: {status}");
    }
    client
        .promote(PromoteRequest {
            name: "shared".into(),
            version: 2,
        })
        .await
        .unwrap();
    let _ = stop.send(());

    // The alias and its history survive a restart.
    let (mut again, _stop) = spawn(root.path()).await;
    let mut watch = again
        .watch_versions(WatchVersionsRequest {
            name: "shared".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(watch.next().await.unwrap().unwrap().version, 2);
    let live = again
        .rollback(RollbackRequest {
            name: "shared".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(live.version, 1);
}

/// Issue 33, finding 4: the cVAE's files published as `shared` went live
/// while the agent skipped them. A name holds one kind of model: a version
/// of another kind, or reading another layout (Stage I's policy as
/// `shared`), is refused at publication with FAILED_PRECONDITION and
/// nothing is kept; one of the same kind is published. A registry written
/// before this (the cVAE's files put under `shared/` by hand) refuses to
/// promote it.
#[tokio::test]
async fn a_name_holds_one_kind_of_model() {
    let root = TempDir::new().unwrap();
    let (mut client, stop) = spawn(root.path()).await;
    let first = publish(&mut client, "shared", &asset("shared"), false)
        .await
        .unwrap();
    assert!(first.live);
    for (other, words) in [
        ("cvae", "shared@live is a policy and this is a cvae"),
        ("pretrain", "features"),
    ] {
        let status = client
            .publish(tokio_stream::iter(chunks("shared", other, 50_000)))
            .await
            .unwrap_err();
        assert_eq!(status.code(), Code::FailedPrecondition, "{other}: {status}");
        assert!(status.message().contains(words), "{other}: {status}");
    }
    let listed = client
        .list(ListModelsRequest {
            name: "shared".into(),
        })
        .await
        .unwrap()
        .into_inner()
        .versions;
    assert_eq!(listed.iter().map(|v| v.version).collect::<Vec<_>>(), [1]);
    let same = publish(&mut client, "shared", &asset("shared"), true)
        .await
        .unwrap();
    assert_eq!((same.version, same.live), (2, true));
    let _ = stop.send(());

    // Version 3 of `shared` holds the cVAE, as an older registry could.
    let planted = root.path().join("shared/3");
    std::fs::create_dir_all(&planted).unwrap();
    for file in ["manifest.json", "model.safetensors"] {
        std::fs::copy(asset("cvae").join(file), planted.join(file)).unwrap();
    }
    let (mut client, stop) = spawn(root.path()).await;
    let status = client
        .promote(PromoteRequest {
            name: "shared".into(),
            version: 3,
        })
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::FailedPrecondition, "{status}");
    let live = client
        .get(GetModelRequest {
            name: "shared".into(),
            version: 0,
        })
        .await
        .unwrap()
        .into_inner()
        .next()
        .await;
    assert!(live.is_some(), "shared@live still answers");
    let _ = stop.send(());
}

#[tokio::test]
async fn publish_get_list_and_watch_over_grpc() {
    let root = TempDir::new().unwrap();
    let (mut client, stop) = spawn(root.path()).await;
    let mut watch = client
        .watch_versions(WatchVersionsRequest {
            name: "pretrain".into(),
        })
        .await
        .unwrap()
        .into_inner();

    let v1 = client
        .publish(tokio_stream::iter(chunks("pretrain", "pretrain", 10_000)))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        (v1.name.as_str(), v1.version, v1.kind.as_str()),
        ("pretrain", 1, "policy")
    );
    let v2 = client
        .publish(tokio_stream::iter(chunks("pretrain", "pretrain", 3_000)))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(v2.version, 2);
    // The first version went live; the second is a candidate.
    assert!(v1.live && !v2.live);
    assert_eq!(watch.next().await.unwrap().unwrap().version, 1);

    // Get streams the header and the exact bytes; version 0 is the live one.
    for (asked, sent) in [(0, 1), (2, 2)] {
        let mut got = client
            .get(GetModelRequest {
                name: "pretrain".into(),
                version: asked,
            })
            .await
            .unwrap()
            .into_inner();
        let first = got.next().await.unwrap().unwrap();
        let Some(Kind::Header(header)) = first.kind else {
            panic!("header first")
        };
        assert_eq!(header.version, sent);
        let mut bytes = Vec::new();
        while let Some(chunk) = got.next().await {
            let Some(Kind::Data(d)) = chunk.unwrap().kind else {
                panic!("data after the header")
            };
            assert!(d.len() <= CHUNK_BYTES);
            bytes.extend(d);
        }
        assert_eq!(
            bytes,
            std::fs::read(asset("pretrain").join("model.safetensors")).unwrap()
        );
    }

    // A version directory is a loadable checkpoint.
    Policy::load(&root.path().join("pretrain").join("1")).unwrap();
    let list = client
        .list(ListModelsRequest {
            name: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(list.versions.len(), 2);

    // A new watcher first gets the live version.
    let mut late = client
        .watch_versions(WatchVersionsRequest {
            name: String::new(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(late.next().await.unwrap().unwrap().version, 1);
    let _ = stop.send(());

    // Versions survive a restart.
    let (mut again, stop) = spawn(root.path()).await;
    let list = again
        .list(ListModelsRequest {
            name: "pretrain".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        list.versions.iter().map(|v| v.version).collect::<Vec<_>>(),
        vec![1, 2]
    );
    let _ = stop.send(());
}

#[tokio::test]
async fn bad_requests_get_the_right_status_and_the_service_keeps_serving() {
    let root = TempDir::new().unwrap();
    let (mut client, stop) = spawn(root.path()).await;
    let status = client
        .get(GetModelRequest {
            name: "nope".into(),
            version: 0,
        })
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::NotFound, "{status}");

    // Each bad publication, the status's words: INVALID_ARGUMENT for all.
    let good = || chunks("pretrain", "pretrain", 10_000);
    let mut no_header = good();
    no_header.remove(0);
    let mut bad_manifest = good();
    bad_manifest[0] = ModelChunk {
        kind: Some(Kind::Header(ModelHeader {
            name: "pretrain".into(),
            manifest_json: "{}".into(),
            version: 0,
            promote: false,
        })),
    };
    let mut bad_weights = good();
    bad_weights.truncate(2);
    let bad_name = chunks("Bad Name!", "pretrain", 10_000);
    for (upload, words) in [
        (bad_name, "invalid model name"),
        (no_header, ""),
        (bad_manifest, "manifest"),
        (bad_weights, "weights"),
    ] {
        let status = client
            .publish(tokio_stream::iter(upload))
            .await
            .unwrap_err();
        assert_eq!(status.code(), Code::InvalidArgument, "{status}");
        assert!(status.message().contains(words), "{status}");
    }

    // Nothing half-written, and the service still publishes.
    assert!(
        client
            .list(ListModelsRequest::default())
            .await
            .unwrap()
            .into_inner()
            .versions
            .is_empty()
    );
    let v = client
        .publish(tokio_stream::iter(chunks("cvae", "cvae", 50_000)))
        .await
        .unwrap()
        .into_inner();
    assert_eq!((v.version, v.kind.as_str()), (1, "cvae"));
    let _ = stop.send(());
}

/// Concurrent fetches of one version into one cache (many trials pinning
/// the same version at once): every fetch sees the whole model.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_fetches_of_a_version_never_see_a_half_written_model() {
    let root = TempDir::new().unwrap();
    let (mut client, stop) = spawn(root.path()).await;
    // The client's publish: a directory that is no checkpoint is refused
    // before anything is sent; the shipped one is version 1.
    let empty = TempDir::new().unwrap();
    let refused = publish(&mut client, "pretrain", empty.path(), false)
        .await
        .unwrap_err();
    assert_eq!(refused.code(), Code::InvalidArgument, "{refused}");
    let v = publish(&mut client, "pretrain", &asset("pretrain"), false)
        .await
        .unwrap();
    assert_eq!((v.name.as_str(), v.version), ("pretrain", 1));
    let cache = TempDir::new().unwrap();
    let fetches = (0..16).map(|_| {
        let mut client = client.clone();
        let cache = cache.path().to_owned();
        tokio::spawn(async move {
            let dir = tandem_registry::fetch(&mut client, "pretrain", 1, &cache)
                .await
                .unwrap();
            Policy::load(&dir).unwrap();
        })
    });
    for f in fetches {
        tokio::time::timeout(Duration::from_secs(120), f)
            .await
            .expect("a fetch hung")
            .unwrap();
    }
    let _ = stop.send(());
}

/// An upload is judged on its header (issue 13: a 255 MB garbage upload was
/// buffered before it was refused, four at once took 1.5 GB): a bad header
/// is refused while its sender is still sending, and at most
/// [`MAX_UPLOADS`] are received at once.
#[tokio::test]
async fn uploads_are_refused_on_their_header_and_bounded_in_number() {
    let dir = TempDir::new().unwrap();
    let (client, _stop) = spawn(dir.path()).await;
    let header = |name: &str, manifest: &str| ModelChunk {
        kind: Some(Kind::Header(ModelHeader {
            name: name.to_owned(),
            manifest_json: manifest.to_owned(),
            version: 0,
            promote: false,
        })),
    };
    // Streams that never end: only an answer on the header returns.
    let endless =
        |first: ModelChunk| tokio_stream::iter(vec![first]).chain(tokio_stream::pending());
    for bad in [header("pretrain", "not json"), header("../etc", "{}")] {
        let mut c = client.clone();
        let refused = tokio::time::timeout(Duration::from_secs(60), c.publish(endless(bad)))
            .await
            .expect("answered on the header, before the upload ends")
            .unwrap_err();
        assert_eq!(refused.code(), Code::InvalidArgument, "{refused}");
    }
    let manifest = std::fs::read_to_string(asset("pretrain").join("manifest.json")).unwrap();
    let mut held = Vec::new();
    for _ in 0..MAX_UPLOADS {
        let mut c = client.clone();
        let first = header("pretrain", &manifest);
        held.push(tokio::spawn(async move { c.publish(endless(first)).await }));
    }
    // One more is refused while those are held open. A probe with a bad
    // header answers at once either way: INVALID_ARGUMENT while the held
    // uploads are still on their way in, RESOURCE_EXHAUSTED once they are.
    let refused = loop {
        let probe = tokio_stream::iter(vec![header("pretrain", "not json")]);
        let status = client.clone().publish(probe).await.unwrap_err();
        match status.code() {
            Code::ResourceExhausted => break status,
            Code::InvalidArgument => tokio::task::yield_now().await,
            _ => panic!("{status}"),
        }
    };
    assert!(refused.message().contains("uploads"), "{refused}");
    for h in held {
        h.abort();
    }
}

/// Issue 33, finding 5: a 255 MB upload with a valid manifest and junk
/// weights was buffered whole before the safetensors header was checked.
/// Now the weights are spooled to disk as they arrive (the spool holds what
/// came so far while the sender is still sending), and junk is refused on
/// its first chunk, before the upload ends.
#[tokio::test]
async fn weights_are_spooled_to_disk_and_junk_is_refused_on_its_first_chunk() {
    let dir = TempDir::new().unwrap();
    let (client, _stop) = spawn(dir.path()).await;
    let upload = chunks("pretrain", "pretrain", 4096);
    let (header, data) = upload.split_first().unwrap();
    // Endless after the chunks given: only an answer before the end returns.
    let endless =
        |chunks: Vec<ModelChunk>| tokio_stream::iter(chunks).chain(tokio_stream::pending());

    let junk = ModelChunk {
        kind: Some(Kind::Data(vec![0xa5; 64 << 10])),
    };
    let refused = tokio::time::timeout(
        Duration::from_secs(60),
        client.clone().publish(endless(vec![header.clone(), junk])),
    )
    .await
    .expect("answered on the weights' first chunk, before the upload ends")
    .unwrap_err();
    assert_eq!(refused.code(), Code::InvalidArgument, "{refused}");
    assert!(refused.message().contains("safetensors"), "{refused}");

    // Half a real model, the sender still sending: it is on disk.
    let half = data.len() / 2;
    let sent: usize = data[..half]
        .iter()
        .map(|c| match &c.kind {
            Some(Kind::Data(d)) => d.len(),
            _ => 0,
        })
        .sum();
    let mut c = client.clone();
    let first = [std::slice::from_ref(header), &data[..half]].concat();
    let held = tokio::spawn(async move { c.publish(endless(first)).await });
    let spool = dir.path().join(".uploads");
    let on_disk = || -> u64 {
        std::fs::read_dir(&spool)
            .into_iter()
            .flatten()
            .filter_map(|e| e.ok()?.metadata().ok())
            .map(|m| m.len())
            .sum()
    };
    tokio::time::timeout(Duration::from_secs(60), async {
        while on_disk() != sent as u64 {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await
    .unwrap_or_else(|_| panic!("{} of the {sent} bytes sent are on disk", on_disk()));
    assert!(sent > 0);
    held.abort();

    // Whole, it is published, and what is served is what was sent.
    let version = client
        .clone()
        .publish(tokio_stream::iter(upload))
        .await
        .unwrap()
        .into_inner();
    let served = std::fs::read(
        dir.path()
            .join("pretrain")
            .join(version.version.to_string())
            .join("model.safetensors"),
    )
    .unwrap();
    assert_eq!(
        served,
        std::fs::read(asset("pretrain").join("model.safetensors")).unwrap()
    );
}
