//! `tandem model list` (the registry's versions), `publish`, `promote` and
//! `rollback`.

use anyhow::{Result, bail};
use clap::Subcommand;
use tandem_proto::names::name;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::{
    ListModelsRequest, ModelVersion, PromoteRequest, RollbackRequest, VersionEventKind,
};
use tandem_registry::GoLive;
use tandem_serving::auth::AuthChannel;

use super::ServerArg;

/// `tandem model …`.
#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// List the registry's model versions.
    List {
        /// Only this name.
        #[arg(long, default_value = "")]
        name: String,
    },
    /// Publish a checkpoint directory (`manifest.json`, `model.safetensors`)
    /// as the next version of NAME: a candidate, unless `--promote` (or it is
    /// NAME's first version).
    Publish {
        /// The model's name (`pretrain`, `cvae`, `shared`, …).
        name: String,
        /// The checkpoint directory.
        dir: std::path::PathBuf,
        /// Make it NAME@live if it passes the gate (see `promote`); else it
        /// stays a candidate and the command fails with the verdict.
        #[arg(long)]
        promote: bool,
        /// With `--promote`: make it live without the gate (recorded in its
        /// history, with who did it).
        #[arg(long, requires = "promote")]
        force: bool,
    },
    /// Make NAME:VERSION live (an admin's command) if it passes the gate a
    /// job's candidate passes: scored beside NAME@live on its kind's
    /// evaluation, it must beat it. The services following NAME load it.
    Promote {
        /// `NAME:VERSION`, e.g. `shared:4`.
        version: String,
        /// Make it live without the gate (recorded in its history, with who
        /// did it).
        #[arg(long)]
        force: bool,
    },
    /// Make the version that was live before NAME's current one live again.
    Rollback {
        /// The model's name.
        name: String,
    },
}

/// Runs `tandem model …`.
pub async fn model(command: &ModelCommand, server: &ServerArg) -> Result<()> {
    let mut client = ModelRegistryClient::new(server.channel()?);
    match command {
        ModelCommand::List { name } => list(&mut client, name, server.json).await,
        ModelCommand::Publish {
            name,
            dir,
            promote,
            force,
        } => {
            let live = match (promote, force) {
                (_, true) => GoLive::Forced,
                (true, false) => GoLive::IfItBeatsLive,
                (false, false) => GoLive::No,
            };
            let version = tandem_registry::publish(&mut client, name, dir, live).await?;
            print_version(&version, server.json);
            if *promote && !version.live {
                let why = version.history.last().and_then(|e| e.evaluation.as_ref());
                bail!(
                    "{}:{} is published as a candidate, not live: {}; promote it with --force to make it live anyway",
                    version.name,
                    version.version,
                    why.map_or("the registry did not make it live", |e| e.verdict.as_str())
                );
            }
            Ok(())
        }
        ModelCommand::Promote { version, force } => {
            let Some((name, Some(number))) = tandem_registry::split_label(version) else {
                bail!("{version:?} is not NAME:VERSION (e.g. shared:4)");
            };
            let live = client
                .promote(PromoteRequest {
                    name: name.to_owned(),
                    version: number,
                    force: *force,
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

fn evaluation_json(e: &tandem_proto::v1::Evaluation) -> serde_json::Value {
    serde_json::json!({
        "metric": e.metric, "candidate": e.candidate, "live_version": e.live_version,
        "live": e.live, "promoted": e.promoted, "verdict": e.verdict})
}

fn print_version(v: &ModelVersion, json: bool) {
    let gate = v.evaluation.as_ref();
    if json {
        let history: Vec<_> = v
            .history
            .iter()
            .map(|e| {
                serde_json::json!({
                    "kind": name(e.kind()), "by": e.by,
                    "at_us": e.at.as_ref().map(tandem_wire::micros_of_timestamp),
                    "evaluation": e.evaluation.as_ref().map(evaluation_json)})
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({"name": v.name, "version": v.version, "kind": v.kind, "size_bytes": v.size_bytes,
                   "created_us": v.created.as_ref().map(tandem_wire::micros_of_timestamp),
                   "live": v.live,
                   "evaluation": gate.map(evaluation_json),
                   "history": history})
        );
    } else {
        let state = if v.live { "live" } else { "candidate" };
        let verdict = gate.map_or(String::new(), |e| format!("  {}", e.verdict));
        let last = v.history.last().map_or(String::new(), |e| {
            let why = e
                .evaluation
                .as_ref()
                .filter(|_| e.kind() != VersionEventKind::Published)
                .map_or(String::new(), |g| format!(": {}", g.verdict));
            format!("  ({} by {}{why})", name(e.kind()), e.by)
        });
        println!(
            "{}:{}  {:<7} {:<9} {:>8} bytes{verdict}{last}",
            v.name, v.version, v.kind, state, v.size_bytes
        );
    }
}
