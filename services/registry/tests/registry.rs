//! The model registry as a real gRPC server on a loopback port.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use tandem_models::Policy;
use tandem_proto::v1::model_chunk::Kind;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::{
    Evaluation, GetModelRequest, ListModelsRequest, ModelChunk, ModelHeader, ModelVersion,
    PromoteRequest, RollbackRequest, VersionEventKind, WatchVersionsRequest,
};
use tandem_registry::{
    Approval, CHUNK_BYTES, Candidacy, Gate, GoLive, MAX_UPLOADS, Registry, RegistryError,
    RegistryService, checkpoint_chunks, publish, serve,
};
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
    spawn_gated(root, None).await
}

/// [`spawn`] with promotions passing `gate`.
async fn spawn_gated(
    root: &std::path::Path,
    gate: Option<Arc<dyn Gate>>,
) -> (
    ModelRegistryClient<AuthChannel>,
    tokio::sync::oneshot::Sender<()>,
) {
    let registry = Arc::new(Registry::open(root).unwrap());
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let service = RegistryService::new(registry, gate);
    tokio::spawn(serve(listener, service, async {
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
/// survives a restart. (Without a gate, only forced promotions move it.)
#[tokio::test]
async fn candidates_go_live_only_when_promoted_and_roll_back() {
    let root = TempDir::new().unwrap();
    let (mut client, stop) = spawn(root.path()).await;
    let publisher = client.clone();
    let publish_one = |live: GoLive| {
        let mut c = publisher.clone();
        async move {
            publish(&mut c, "shared", &asset("shared"), live)
                .await
                .unwrap()
        }
    };
    assert!(
        publish_one(GoLive::No).await.live,
        "the first version goes live"
    );
    let mut watch = client
        .watch_versions(WatchVersionsRequest {
            name: "shared".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(watch.next().await.unwrap().unwrap().version, 1);
    assert!(
        !publish_one(GoLive::No).await.live,
        "version 2 is a candidate"
    );
    assert!(
        !publish_one(GoLive::No).await.live,
        "version 3 is a candidate"
    );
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
    // No gate serves beside this registry: only a forced promotion passes.
    let ungated = client
        .promote(PromoteRequest {
            name: "shared".into(),
            version: 3,
            force: false,
        })
        .await
        .unwrap_err();
    assert_eq!(ungated.code(), Code::FailedPrecondition, "{ungated}");
    assert!(ungated.message().contains("no gate"), "{ungated}");

    let promoted = client
        .promote(PromoteRequest {
            name: "shared".into(),
            version: 3,
            force: true,
        })
        .await
        .unwrap()
        .into_inner();
    assert!(promoted.live && promoted.version == 3);
    assert_eq!(watch.next().await.unwrap().unwrap().version, 3);
    assert_eq!(live_versions(&listed().await), [3]);
    assert_eq!(rollback_to(&listed().await), [(3, 1)]);
    // Publishing with a forced promote (an admin's upload) goes live at once.
    let v4 = publish_one(GoLive::Forced).await;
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
                force: true,
            })
            .await
            .unwrap_err();
        assert_eq!(status.code(), Code::NotFound, "{name}:{version}: {status}");
    }
    client
        .promote(PromoteRequest {
            name: "shared".into(),
            version: 2,
            force: true,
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
    let first = publish(&mut client, "shared", &asset("shared"), GoLive::No)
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
    let same = publish(&mut client, "shared", &asset("shared"), GoLive::Forced)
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
    // Not even forced.
    let status = client
        .promote(PromoteRequest {
            name: "shared".into(),
            version: 3,
            force: true,
        })
        .await
        .unwrap_err();
    assert_eq!(status.code(), Code::FailedPrecondition, "{status}");
    assert!(status.message().contains("another kind"), "{status}");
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
            force: false,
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
    let refused = publish(&mut client, "pretrain", empty.path(), GoLive::No)
        .await
        .unwrap_err();
    assert!(
        matches!(refused, tandem_registry::ClientError::Checkpoint { .. }),
        "{refused}"
    );
    assert_eq!(
        tonic::Status::from(refused).code(),
        Code::InvalidArgument,
        "a bad checkpoint is the caller's to mend"
    );
    let v = publish(&mut client, "pretrain", &asset("pretrain"), GoLive::No)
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
            force: false,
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

/// A gate that scores a version by its manifest's `score` metric: the
/// registry's part of a promotion (what it refuses, records and moves),
/// apart from how the trainer scores models.
#[derive(Debug)]
struct ScoreGate;

fn score_of(dir: &std::path::Path) -> f64 {
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    manifest["metrics"]["score"].as_f64().unwrap()
}

impl Gate for ScoreGate {
    fn evaluate(&self, c: &Candidacy) -> Evaluation {
        let (candidate, live) = (score_of(&c.dir), score_of(&c.live_dir));
        Evaluation {
            metric: "score".into(),
            candidate,
            live_version: c.live.version,
            live,
            promoted: candidate > live,
            verdict: format!("score {candidate} against {live}"),
        }
    }
}

/// The shipped `pretrain` checkpoint with `score` in its manifest's
/// metrics.
fn scored(score: f64) -> TempDir {
    let dir = TempDir::new().unwrap();
    let mut manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(asset("pretrain").join("manifest.json")).unwrap())
            .unwrap();
    manifest["metrics"]["score"] = score.into();
    std::fs::write(dir.path().join("manifest.json"), manifest.to_string()).unwrap();
    std::fs::copy(
        asset("pretrain").join("model.safetensors"),
        dir.path().join("model.safetensors"),
    )
    .unwrap();
    dir
}

/// The kinds of a version's history, oldest first.
fn kinds(v: &ModelVersion) -> Vec<VersionEventKind> {
    v.history.iter().map(|e| e.kind()).collect()
}

/// Issue 33, finding 4: a manual promote of any loadable model went live at
/// once. Now a promotion passes the gate (it must beat the live version),
/// a publication with promote too; `force` skips it; each version's history
/// says what happened and who did it, and survives a restart.
#[tokio::test]
async fn a_promotion_passes_the_gate_unless_forced_and_the_history_says_who() {
    use VersionEventKind::{Forced, Promoted, Published, Refused, RolledBack};
    let root = TempDir::new().unwrap();
    let (mut client, stop) = spawn_gated(root.path(), Some(Arc::new(ScoreGate))).await;
    let publisher = client.clone();
    let put = |score: f64, live: GoLive| {
        let mut c = publisher.clone();
        async move {
            publish(&mut c, "pretrain", scored(score).path(), live)
                .await
                .unwrap()
        }
    };
    let v1 = put(1.0, GoLive::No).await;
    assert_eq!(kinds(&v1), [Published, Promoted], "the first goes live");
    let worse = put(0.5, GoLive::No).await;
    let better = put(2.0, GoLive::No).await;
    assert_eq!((worse.version, better.version), (2, 3));
    let promote = |version: u32, force: bool| PromoteRequest {
        name: "pretrain".into(),
        version,
        force,
    };

    // Worse than the live version: refused with the verdict, and recorded.
    let refused = client.promote(promote(2, false)).await.unwrap_err();
    assert_eq!(refused.code(), Code::FailedPrecondition, "{refused}");
    assert!(
        refused.message().contains("score 0.5 against 1") && refused.message().contains("force"),
        "{refused}"
    );
    let listed = |client: &ModelRegistryClient<AuthChannel>| {
        let mut c = client.clone();
        async move {
            c.list(ListModelsRequest {
                name: "pretrain".into(),
            })
            .await
            .unwrap()
            .into_inner()
            .versions
        }
    };
    let now = listed(&client).await;
    assert_eq!(live_versions(&now), [1]);
    assert_eq!(kinds(&now[1]), [Published, Refused]);
    let gate = now[1].history[1].evaluation.clone().unwrap();
    assert_eq!((gate.live_version, gate.promoted), (1, false));
    assert_eq!(now[1].history[1].by, "anonymous (127.0.0.1)");

    // Better: live, by the gate.
    let live = client
        .promote(promote(3, false))
        .await
        .unwrap()
        .into_inner();
    assert_eq!((live.version, live.live), (3, true));
    assert_eq!(kinds(&live), [Published, Promoted]);
    assert!(live.history[1].evaluation.as_ref().unwrap().promoted);

    // Forced past the gate: live, and the history says so.
    let forced = client.promote(promote(2, true)).await.unwrap().into_inner();
    assert_eq!((forced.version, forced.live), (2, true));
    assert_eq!(kinds(&forced), [Published, Refused, Forced]);
    assert_eq!(forced.history[2].by, "anonymous (127.0.0.1)");
    assert!(forced.history[2].evaluation.is_none());
    let back = client
        .rollback(RollbackRequest {
            name: "pretrain".into(),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(back.version, 3);
    assert_eq!(kinds(&back), [Published, Promoted, RolledBack]);

    // A publication with promote passes the same gate: stored either way,
    // live only if it beats the live version (or forced).
    let low = put(0.1, GoLive::IfItBeatsLive).await;
    assert_eq!((low.version, low.live), (4, false));
    assert_eq!(kinds(&low), [Published, Refused]);
    let high = put(9.0, GoLive::IfItBeatsLive).await;
    assert_eq!((high.version, high.live), (5, true));
    assert_eq!(kinds(&high), [Published, Promoted]);
    let pushed = put(0.2, GoLive::Forced).await;
    assert_eq!((pushed.version, pushed.live), (6, true));
    assert_eq!(kinds(&pushed), [Published, Forced]);
    let _ = stop.send(());

    // The histories survive a restart.
    let (again, _stop) = spawn(root.path()).await;
    let after = listed(&again).await;
    assert_eq!(
        after.iter().map(kinds).collect::<Vec<_>>(),
        [
            vec![Published, Promoted],
            vec![Published, Refused, Forced],
            vec![Published, Promoted, RolledBack],
            vec![Published, Refused],
            vec![Published, Promoted],
            vec![Published, Forced],
        ]
    );
    assert_eq!(live_versions(&after), [6]);
}

/// A gate's evaluation holds only against the live version it compared
/// with: if the alias moved meanwhile the promotion is refused as moved
/// (ABORTED over gRPC), and nothing is recorded or moved.
#[test]
fn a_gate_that_compared_with_an_older_live_version_moves_nothing() {
    let root = TempDir::new().unwrap();
    let registry = Registry::open(root.path()).unwrap();
    for score in [1.0, 2.0, 3.0] {
        let dir = scored(score);
        registry
            .publish_dir("pretrain", dir.path(), Default::default())
            .unwrap();
    }
    registry
        .promote("pretrain", 2, "root", Approval::Forced)
        .unwrap();
    let stale = Evaluation {
        live_version: 1,
        promoted: true,
        ..Evaluation::default()
    };
    let err = registry
        .promote("pretrain", 3, "root", Approval::Gate(stale))
        .unwrap_err();
    assert!(
        matches!(
            err,
            RegistryError::Moved {
                live: 2,
                compared: 1,
                ..
            }
        ),
        "{err}"
    );
    let now = registry.list("pretrain");
    assert_eq!(live_versions(&now), [2]);
    assert_eq!(kinds(&now[2]), [VersionEventKind::Published]);
}
