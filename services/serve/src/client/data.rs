//! `tandem data …`: list recorded trials and export their steps (or a
//! study's tables).

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use tandem_proto::v1::datastore_client::DatastoreClient;
use tandem_proto::v1::{
    ExportFormat, ListRecordedTrialsRequest, RetrieveSamplesRequest, TrialKind,
};
use tandem_serving::auth::AuthChannel;
use tokio_stream::StreamExt;

use super::ServerArg;
use super::rows::{StepRow, csv_header};
use tandem_proto::names::name_of;

/// `tandem data …`.
#[derive(Debug, Subcommand)]
pub enum DataCommand {
    /// Write recorded steps (all trials, or those named) as JSON lines or CSV.
    Export(ExportArgs),
    /// List recorded trials.
    List,
}

/// Export formats.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Format {
    /// One JSON object per step.
    Jsonl,
    /// A header and one row per step.
    Csv,
}

/// Arguments of `tandem data export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Output format.
    #[arg(long, value_enum, default_value = "jsonl")]
    format: Format,
    /// Trials to export (default: every recorded trial).
    #[arg(long, value_delimiter = ',')]
    trial: Vec<String>,
    /// Only trials of this kind.
    #[arg(long, value_parser = ["manual", "shared", "autonomous"])]
    kind: Option<String>,
    /// Only trials of this human (preset or operator name).
    #[arg(long)]
    human: Option<String>,
    /// Output file (default: stdout); with `--study`, the directory the
    /// study's files go in.
    #[arg(long)]
    out: Option<PathBuf>,
    /// A study's data instead (participants, events, answers, trials,
    /// steps, the definition and a README of the columns), one file per
    /// table into `--out`.
    #[arg(long, conflicts_with_all = ["trial", "kind", "human"], requires = "out")]
    study: Option<String>,
}

fn kind_of(name: Option<&str>) -> TrialKind {
    match name {
        Some("manual") => TrialKind::Manual,
        Some("shared") => TrialKind::Shared,
        Some("autonomous") => TrialKind::Autonomous,
        _ => TrialKind::Unspecified,
    }
}

/// Runs a `tandem data` command.
pub async fn data(command: &DataCommand, server: &ServerArg) -> Result<()> {
    let mut client = DatastoreClient::new(server.channel()?);
    match command {
        DataCommand::List => list(&mut client, server.json).await,
        DataCommand::Export(ExportArgs {
            study: Some(study),
            out: Some(dir),
            format,
            ..
        }) => export_study(server, study, *format, dir).await,
        DataCommand::Export(args) => export_steps(&mut client, args).await,
    }
}

/// The request listing recorded trials of `kind` (and of `human`).
fn listing(kind: TrialKind, human: Option<String>) -> ListRecordedTrialsRequest {
    ListRecordedTrialsRequest {
        kind: kind as i32,
        human: human.unwrap_or_default(),
        ..ListRecordedTrialsRequest::default()
    }
}

/// `tandem data list`: every recorded trial, a line each (JSON with `json`).
async fn list(client: &mut DatastoreClient<AuthChannel>, json: bool) -> Result<()> {
    let trials = client
        .list_trials(listing(TrialKind::Unspecified, None))
        .await?
        .into_inner()
        .trials;
    for t in trials {
        if json {
            println!(
                "{}",
                serde_json::json!({"id": t.id, "kind": t.kind().as_str_name(), "human": t.human,
                       "agent_version": t.agent_version, "steps": t.steps, "ended": t.ended})
            );
        } else {
            println!(
                "{}  {:<10} human {:<12} agent {:<10} steps {:>3}{}",
                t.id,
                name_of::<TrialKind>(t.kind),
                t.human,
                t.agent_version,
                t.steps,
                if t.ended { "" } else { "  (not ended)" }
            );
        }
    }
    Ok(())
}

/// `tandem data export --study`: the study's files into `dir`.
async fn export_study(server: &ServerArg, study: &str, format: Format, dir: &Path) -> Result<()> {
    let format = match format {
        Format::Csv => ExportFormat::Csv,
        Format::Jsonl => ExportFormat::Jsonl,
    };
    let files = super::study::export(server, study, format, dir).await?;
    if server.json {
        println!(
            "{}",
            serde_json::json!({"study": study, "dir": dir, "files": files})
        );
    } else {
        println!(
            "wrote {} files of study {study} to {}",
            files.len(),
            dir.display()
        );
    }
    Ok(())
}

/// `tandem data export`: the steps of the trials asked for, as CSV or
/// JSON Lines, to `--out` or stdout.
async fn export_steps(client: &mut DatastoreClient<AuthChannel>, args: &ExportArgs) -> Result<()> {
    let listed = client
        .list_trials(listing(kind_of(args.kind.as_deref()), args.human.clone()))
        .await?
        .into_inner()
        .trials;
    let ids: Vec<String> = if args.trial.is_empty() {
        listed.iter().map(|t| t.id.clone()).collect()
    } else {
        args.trial.clone()
    };
    let mut out: Box<dyn Write> = match &args.out {
        Some(path) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(path)
                .with_context(|| format!("cannot write {}", path.display()))?,
        )),
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    if ids.is_empty() {
        if let Format::Csv = args.format {
            writeln!(out, "{}", csv_header()?)?;
        }
        out.flush()?;
        return Ok(());
    }
    let human_of: HashMap<String, String> = listed.into_iter().map(|t| (t.id, t.human)).collect();
    let mut steps = client
        .retrieve_samples(RetrieveSamplesRequest {
            trial_ids: ids,
            follow: false,
        })
        .await?
        .into_inner();
    let mut sink = match args.format {
        Format::Csv => Sink::Csv(Box::new(csv::Writer::from_writer(out))),
        Format::Jsonl => Sink::Json(out),
    };
    let mut rows = 0_u64;
    while let Some(step) = steps.next().await {
        let step = step?;
        rows += 1;
        let human = human_of.get(&step.trial_id).map_or("", String::as_str);
        match &mut sink {
            Sink::Json(out) => {
                serde_json::to_writer(&mut *out, &StepRow::new(&step, human, |l| l))?;
                writeln!(out)?;
            }
            Sink::Csv(w) => w.serialize(StepRow::new(&step, human, |l| l.to_string()))?,
        }
    }
    match sink {
        Sink::Json(mut out) => out.flush()?,
        // The csv writer heads the first row; an export of empty
        // trials still gets its header.
        Sink::Csv(w) if rows == 0 => {
            let mut out = w.into_inner().map_err(|e| e.into_error())?;
            writeln!(out, "{}", csv_header()?)?;
            out.flush()?;
        }
        Sink::Csv(mut w) => w.flush()?,
    }
    Ok(())
}

/// Where exported rows go.
enum Sink {
    Json(Box<dyn Write>),
    Csv(Box<csv::Writer<Box<dyn Write>>>),
}
