//! `tandem model list`: the registry's versions.

use anyhow::Result;
use tandem_proto::v1::ListModelsRequest;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;

use super::ServerArg;

/// Runs `tandem model list`.
pub async fn models(name: &str, server: &ServerArg) -> Result<()> {
    let mut client = ModelRegistryClient::new(server.channel()?);
    let versions = client
        .list(ListModelsRequest {
            name: name.to_owned(),
        })
        .await?
        .into_inner()
        .versions;
    for v in versions {
        if server.json {
            println!(
                "{}",
                serde_json::json!({"name": v.name, "version": v.version, "kind": v.kind, "size_bytes": v.size_bytes,
                       "created_us": v.created.as_ref().map(tandem_orchestrator::micros)})
            );
        } else {
            println!(
                "{}:{}  {:<7} {:>8} bytes",
                v.name, v.version, v.kind, v.size_bytes
            );
        }
    }
    Ok(())
}
