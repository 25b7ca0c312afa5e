//! `tandem model list` (the registry's versions), `publish`, `promote` and
//! `rollback`.

use anyhow::{Result, bail};
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::{ListModelsRequest, ModelVersion, PromoteRequest, RollbackRequest};
use tandem_serving::auth::AuthChannel;

use super::ServerArg;
use crate::ModelCommand;

/// Runs `tandem model …`.
pub async fn model(command: &ModelCommand, server: &ServerArg) -> Result<()> {
    let mut client = ModelRegistryClient::new(server.channel()?);
    match command {
        ModelCommand::List { name } => list(&mut client, name, server.json).await,
        ModelCommand::Publish { name, dir, promote } => {
            let version = tandem_registry::publish(&mut client, name, dir, *promote).await?;
            print_version(&version, server.json);
            Ok(())
        }
        ModelCommand::Promote { version } => {
            let Some((name, Some(number))) = tandem_registry::split_label(version) else {
                bail!("{version:?} is not NAME:VERSION (e.g. shared:4)");
            };
            let live = client
                .promote(PromoteRequest {
                    name: name.to_owned(),
                    version: number,
                })
                .await?
                .into_inner();
            print_version(&live, server.json);
            Ok(())
        }
        ModelCommand::Rollback { name } => {
            let live = client
                .rollback(RollbackRequest { name: name.clone() })
                .await?
                .into_inner();
            print_version(&live, server.json);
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
    let gate = v.evaluation.as_ref();
    if json {
        println!(
            "{}",
            serde_json::json!({"name": v.name, "version": v.version, "kind": v.kind, "size_bytes": v.size_bytes,
                   "created_us": v.created.as_ref().map(tandem_orchestrator::micros),
                   "live": v.live,
                   "evaluation": gate.map(|e| serde_json::json!({
                       "metric": e.metric, "candidate": e.candidate, "live_version": e.live_version,
                       "live": e.live, "promoted": e.promoted, "verdict": e.verdict}))})
        );
    } else {
        let state = if v.live { "live" } else { "candidate" };
        let verdict = gate.map_or(String::new(), |e| format!("  {}", e.verdict));
        println!(
            "{}:{}  {:<7} {:<9} {:>8} bytes{verdict}",
            v.name, v.version, v.kind, state, v.size_bytes
        );
    }
}
