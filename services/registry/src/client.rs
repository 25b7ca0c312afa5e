//! The registry from another process: publishing a checkpoint directory, and
//! following a name, every new version fetched over gRPC into a local cache
//! directory and handed over.

use std::path::{Path, PathBuf};

use tandem_models::{MANIFEST_FILE, WEIGHTS_FILE};
use tandem_proto::v1::model_chunk::Kind;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::{
    GetModelRequest, ModelChunk, ModelHeader, ModelVersion, WatchVersionsRequest,
};
use tandem_serving::auth::AuthChannel;
use tokio_stream::StreamExt;

use crate::error::ClientError;

/// A checkpoint directory as a `Publish` stream: the header with its
/// manifest, then the weights in chunks of at most `chunk_bytes`.
///
/// # Errors
/// The directory's files cannot be read.
pub fn checkpoint_chunks(
    name: &str,
    dir: &Path,
    chunk_bytes: usize,
) -> std::io::Result<Vec<ModelChunk>> {
    let header = ModelHeader {
        name: name.to_owned(),
        manifest_json: std::fs::read_to_string(dir.join(MANIFEST_FILE))?,
        version: 0,
        promote: false,
        force: false,
    };
    let weights = std::fs::read(dir.join(WEIGHTS_FILE))?;
    let data = weights
        .chunks(chunk_bytes.max(1))
        .map(|c| Kind::Data(c.to_vec()));
    Ok(std::iter::once(Kind::Header(header))
        .chain(data)
        .map(|kind| ModelChunk { kind: Some(kind) })
        .collect())
}

/// Whether a publication asks to go live.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum GoLive {
    /// A candidate (live only as the name's first version).
    #[default]
    No,
    /// Live if it passes the gate, as a promotion does.
    IfItBeatsLive,
    /// Live past the gate (recorded in its history).
    Forced,
}

/// Publishes the checkpoint in `dir` (`manifest.json`, `model.safetensors`)
/// as the next version of `name`, going live as `live` asks (a name's first
/// version always does).
///
/// # Errors
/// [`ClientError::Checkpoint`] if the directory cannot be read; else the
/// registry's status (a bad checkpoint is its INVALID_ARGUMENT).
pub async fn publish(
    client: &mut ModelRegistryClient<AuthChannel>,
    name: &str,
    dir: &Path,
    live: GoLive,
) -> Result<ModelVersion, ClientError> {
    let mut chunks = checkpoint_chunks(name, dir, crate::CHUNK_BYTES).map_err(|source| {
        ClientError::Checkpoint {
            dir: dir.to_owned(),
            source,
        }
    })?;
    if let Some(ModelChunk {
        kind: Some(Kind::Header(header)),
    }) = chunks.first_mut()
    {
        header.promote = live != GoLive::No;
        header.force = live == GoLive::Forced;
    }
    Ok(client
        .publish(tokio_stream::iter(chunks))
        .await?
        .into_inner())
}

/// Downloads `name` version `version` into `cache/name/version/`.
///
/// # Errors
/// The registry's status, or [`ClientError::Cache`] if the cache cannot be
/// written.
pub async fn fetch(
    client: &mut ModelRegistryClient<AuthChannel>,
    name: &str,
    version: u32,
    cache: &Path,
) -> Result<PathBuf, ClientError> {
    let mut stream = client
        .get(GetModelRequest {
            name: name.to_owned(),
            version,
        })
        .await?
        .into_inner();
    let mut manifest = None;
    let mut weights = Vec::new();
    while let Some(chunk) = stream.next().await {
        match chunk?.kind {
            Some(Kind::Header(h)) => manifest = Some(h.manifest_json),
            Some(Kind::Data(d)) => weights.extend(d),
            None => {}
        }
    }
    let manifest = manifest.ok_or(ClientError::NoHeader)?;
    let dir = cache.join(name).join(version.to_string());
    // Written whole into a scratch directory, then renamed into place: a
    // version is immutable, so when several fetches of it race (concurrent
    // `Prepare`s), one rename wins and nobody reads a half-written file.
    let write = || -> std::io::Result<()> {
        let parent = cache.join(name);
        std::fs::create_dir_all(&parent)?;
        let scratch = tempfile::Builder::new()
            .prefix(".fetching-")
            .tempdir_in(&parent)?;
        std::fs::write(scratch.path().join(MANIFEST_FILE), &manifest)?;
        std::fs::write(scratch.path().join(WEIGHTS_FILE), &weights)?;
        match std::fs::rename(scratch.path(), &dir) {
            Ok(()) => Ok(()),
            Err(_) if dir.join(WEIGHTS_FILE).is_file() => Ok(()),
            Err(e) => Err(e),
        }
    };
    write().map_err(|source| {
        tracing::error!(dir = %dir.display(), error = %source, "cannot cache a fetched model");
        ClientError::Cache {
            label: format!("{name}:{version}"),
            source,
        }
    })?;
    Ok(dir)
}

/// Watches `name` and calls `on_version(dir, version)` for the live
/// version and each one that goes live after it, each fetched into `cache`
/// first. Returns when the watch ends.
///
/// # Errors
/// The status that ended the watch or a fetch.
pub async fn follow(
    mut client: ModelRegistryClient<AuthChannel>,
    name: String,
    cache: PathBuf,
    mut on_version: impl FnMut(PathBuf, ModelVersion),
) -> Result<(), ClientError> {
    let mut versions = client
        .watch_versions(WatchVersionsRequest { name })
        .await?
        .into_inner();
    while let Some(version) = versions.next().await {
        let version = version?;
        let dir = fetch(&mut client, &version.name, version.version, &cache).await?;
        on_version(dir, version);
    }
    Ok(())
}
