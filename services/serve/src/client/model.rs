//! `tandem model list` (the registry's versions) and `tandem model publish`.

use anyhow::Result;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::{ListModelsRequest, ModelVersion};
use tandem_serving::auth::AuthChannel;

use super::ServerArg;
use crate::ModelCommand;

/// Runs `tandem model …`.
pub async fn model(command: &ModelCommand, server: &ServerArg) -> Result<()> {
    let mut client = ModelRegistryClient::new(server.channel()?);
    match command {
        ModelCommand::List { name } => list(&mut client, name, server.json).await,
        ModelCommand::Publish { name, dir } => {
            let version = tandem_registry::publish(&mut client, name, dir).await?;
            print_version(&version, server.json);
            Ok(())
        }
    }
}

async fn list(client: &mut ModelRegistryClient<AuthChannel>, name: &str, json: bool) -> Result<()> {
    let versions = client
        .list(ListModelsRequest {
            name: name.to_owned(),
        })
        .await?
        .into_inner()
        .versions;
    for v in &versions {
        print_version(v, json);
    }
    Ok(())
}

fn print_version(v: &ModelVersion, json: bool) {
    if json {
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
