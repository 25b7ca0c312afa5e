//! `tandem study …` (create a study from its JSON file, list studies, make
//! participant links, follow the participants, delete a study) and the
//! study export of
//! `tandem data export --study`.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use tandem_proto::v1::studies_client::StudiesClient;
use tandem_proto::v1::{self, ExportFormat};
use tandem_serving::auth::AuthChannel;
use tandem_wire::study::{StudyJson, stage_name};

use super::ServerArg;

/// `tandem study …`.
#[derive(Debug, Subcommand)]
pub enum StudyCommand {
    /// Create a study from its definition (a JSON file: see
    /// docs/studies.md).
    Create {
        /// The definition.
        file: std::path::PathBuf,
    },
    /// List the studies.
    List,
    /// Make participant links: one code each (the data's label).
    Links {
        /// The study.
        name: String,
        /// How many.
        #[arg(long, default_value_t = 1)]
        count: u32,
        /// The web UI's address the links start with.
        #[arg(long, default_value = "http://127.0.0.1:8080")]
        base_url: String,
    },
    /// A study's participants and where each is.
    Participants {
        /// The study.
        name: String,
    },
    /// Delete a study: its definition, participants, answers and events
    /// (an admin's token). Refused while one of its trials runs.
    Delete {
        /// The study.
        name: String,
        /// Also delete the trials its participants played and their steps
        /// (else they stay in the datastore).
        #[arg(long)]
        trials: bool,
    },
}

/// Runs `tandem study …`.
pub async fn study(command: &StudyCommand, server: &ServerArg) -> Result<()> {
    let mut client = StudiesClient::new(server.channel()?);
    let (client, json) = (&mut client, server.json);
    match command {
        StudyCommand::Create { file } => create(client, json, file).await,
        StudyCommand::List => list(client, json).await,
        StudyCommand::Links {
            name,
            count,
            base_url,
        } => links(client, json, name, *count, base_url).await,
        StudyCommand::Participants { name } => participants(client, json, name).await,
        StudyCommand::Delete { name, trials } => delete(client, json, name, *trials).await,
    }
}

/// The client every study command calls.
type Client = StudiesClient<AuthChannel>;

/// `tandem study create FILE`.
async fn create(client: &mut Client, json: bool, file: &Path) -> Result<()> {
    let text =
        std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    let definition: StudyJson = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a study definition", file.display()))?;
    let study = client
        .create_study(v1::CreateStudyRequest {
            definition: Some(v1::StudyDefinition::from(&definition)),
        })
        .await?
        .into_inner();
    let def = study.definition.unwrap_or_default();
    if json {
        println!(
            "{}",
            serde_json::json!({"name": def.name, "blocks": def.blocks.len()})
        );
    } else {
        println!("created study {} ({} blocks)", def.name, def.blocks.len());
    }
    Ok(())
}

/// `tandem study list`.
async fn list(client: &mut Client, json: bool) -> Result<()> {
    let studies = client
        .list_studies(v1::ListStudiesRequest {})
        .await?
        .into_inner()
        .studies;
    for s in studies {
        let def = s.definition.unwrap_or_default();
        if json {
            println!(
                "{}",
                serde_json::json!({"name": def.name, "blocks": def.blocks.len(),
                    "participants": s.participants, "finished": s.finished})
            );
        } else {
            println!(
                "{:<24} {} blocks  {} participants, {} finished",
                def.name,
                def.blocks.len(),
                s.participants,
                s.finished
            );
        }
    }
    Ok(())
}

/// `tandem study links NAME`: `count` new participants' links under
/// `base_url`.
async fn links(
    client: &mut Client,
    json: bool,
    name: &str,
    count: u32,
    base_url: &str,
) -> Result<()> {
    let made = client
        .add_participants(v1::AddParticipantsRequest {
            study: name.to_owned(),
            count,
        })
        .await?
        .into_inner()
        .participants;
    let base = base_url.trim_end_matches('/');
    for p in made {
        let link = format!("{base}/p/{}", p.code);
        if json {
            println!("{}", serde_json::json!({"code": p.code, "link": link}));
        } else {
            println!("{link}");
        }
    }
    Ok(())
}

/// `tandem study participants NAME`.
async fn participants(client: &mut Client, json: bool, name: &str) -> Result<()> {
    let found = client
        .list_participants(v1::ListParticipantsRequest {
            study: name.to_owned(),
        })
        .await?
        .into_inner()
        .participants;
    for p in found {
        if json {
            println!(
                "{}",
                serde_json::json!({"code": p.code, "stage": stage_name(p.stage),
                    "block": p.block, "episode": p.episode, "trials": p.trial_ids.len()})
            );
        } else {
            println!(
                "{}  {:<13} block {:<3} episode {:<3} {} trials",
                p.code,
                stage_name(p.stage),
                p.block.map_or("-".to_owned(), |b| b.to_string()),
                p.episode,
                p.trial_ids.len()
            );
        }
    }
    Ok(())
}

/// `tandem study delete NAME`.
async fn delete(client: &mut Client, json: bool, name: &str, trials: bool) -> Result<()> {
    let gone = client
        .delete_study(v1::DeleteStudyRequest {
            study: name.to_owned(),
            trials,
        })
        .await?
        .into_inner();
    if json {
        println!(
            "{}",
            serde_json::json!({"name": name, "participants": gone.participants,
                "trials": gone.trials})
        );
    } else {
        println!(
            "deleted study {name}: {} participants, {} trials",
            gone.participants, gone.trials
        );
    }
    Ok(())
}

/// Writes study `name`'s export into the directory `out`, one file per
/// table; returns the files written.
///
/// # Errors
/// The platform's error, or a file that cannot be written.
pub async fn export(
    server: &ServerArg,
    name: &str,
    format: ExportFormat,
    out: &Path,
) -> Result<Vec<String>> {
    let mut client = StudiesClient::new(server.channel()?);
    let mut stream = client
        .export_study(v1::ExportStudyRequest {
            study: name.to_owned(),
            format: format as i32,
        })
        .await?
        .into_inner();
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut files: Vec<String> = Vec::new();
    let mut file: Option<std::io::BufWriter<std::fs::File>> = None;
    while let Some(chunk) = stream.message().await? {
        if chunk.file.contains(['/', '\\']) || chunk.file.starts_with('.') {
            bail!(
                "the platform sent a file name that is not one: {:?}",
                chunk.file
            );
        }
        if files.last() != Some(&chunk.file) {
            if let Some(mut f) = file.take() {
                f.flush()?;
            }
            let path = out.join(&chunk.file);
            file = Some(std::io::BufWriter::new(
                std::fs::File::create(&path)
                    .with_context(|| format!("cannot write {}", path.display()))?,
            ));
            files.push(chunk.file.clone());
        }
        if let Some(f) = file.as_mut() {
            f.write_all(&chunk.data)?;
        }
    }
    if let Some(mut f) = file.take() {
        f.flush()?;
    }
    Ok(files)
}
