//! Following the model registry: every new version of a name is fetched over
//! gRPC into a local cache directory, loaded and swapped in.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use tandem_models::{MANIFEST_FILE, WEIGHTS_FILE};
use tandem_proto::v1::model_chunk::Kind;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::{GetModelRequest, WatchVersionsRequest};
use tokio_stream::StreamExt;
use tonic::Status;
use tonic::transport::Channel;

use crate::model::{LoadedModel, ModelSlot};

/// Downloads `name` version `version` into `cache/name/version/`.
async fn fetch(
    client: &mut ModelRegistryClient<Channel>,
    name: &str,
    version: u32,
    cache: &Path,
) -> Result<PathBuf, Status> {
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
    let manifest = manifest.ok_or_else(|| Status::data_loss("the registry sent no header"))?;
    let dir = cache.join(name).join(version.to_string());
    let write = |dir: &Path| -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join(MANIFEST_FILE), &manifest)?;
        std::fs::write(dir.join(WEIGHTS_FILE), &weights)
    };
    write(&dir).map_err(|e| Status::internal(format!("caching {}: {e}", dir.display())))?;
    Ok(dir)
}

/// Watches the registry for `name` and serves each new version as it
/// arrives (the current one first). Returns when the watch ends; a version
/// that fails to load is logged and skipped, the previous one stays.
///
/// # Errors
/// The status that ended the watch.
pub async fn follow_registry(
    mut client: ModelRegistryClient<Channel>,
    name: String,
    cache: PathBuf,
    slot: Arc<ModelSlot>,
) -> Result<(), Status> {
    let mut versions = client
        .watch_versions(WatchVersionsRequest { name: name.clone() })
        .await?
        .into_inner();
    while let Some(version) = versions.next().await {
        let version = version?;
        let dir = fetch(&mut client, &version.name, version.version, &cache).await?;
        let label = format!("{}:{}", version.name, version.version);
        match tokio::task::spawn_blocking(move || LoadedModel::load(&dir, label)).await {
            Ok(Ok(model)) => slot.set(model),
            Ok(Err(e)) => tracing::warn!(error = %e, "skipping a version that does not load"),
            Err(e) => tracing::warn!(error = %e, "loading a version panicked"),
        }
    }
    Ok(())
}
