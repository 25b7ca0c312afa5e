//! Serving each new version the model registry publishes.

use std::path::PathBuf;
use std::sync::Arc;

use tandem_models::Policy;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_registry::follow_into;
use tonic::Status;
use tonic::transport::Channel;

use crate::model::ModelSlot;

/// Watches the registry for `name` and serves each new version as it
/// arrives (the current one first). A version that fails to load is logged
/// and skipped; the previous one stays.
///
/// # Errors
/// The status that ended the watch.
pub async fn follow_registry(
    client: ModelRegistryClient<Channel>,
    name: String,
    cache: PathBuf,
    slot: Arc<ModelSlot>,
) -> Result<(), Status> {
    follow_into(client, name, cache, slot, Policy::load).await
}
