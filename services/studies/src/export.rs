//! A study's data as files: one per table (CSV or JSON Lines), the
//! definition, and a README of the columns. The recruitment ids' hashes
//! are exported; the salt and the ids never are.

use serde::Serialize;
use tandem_datastore::Datastore;
use tandem_datastore::study::{Answer as AnswerValue, StudyRow, StudyStore};
use tandem_proto::study::{StudyJson, questionnaire_of};
use tandem_proto::trial::TICK_LABEL;
use tandem_proto::v1;
use tokio::sync::mpsc;
use tonic::Status;

use super::answers::attention;
use super::rules::{FINAL, PRACTICE};
use tandem_orchestrator::TrialConfig;

/// Bytes per chunk on the wire.
const CHUNK: usize = 64 * 1024;

/// What the export's README says of each file and column.
const README: &str = include_str!("export_readme.md");

type Sender = mpsc::Sender<Result<v1::ExportChunk, Status>>;

#[derive(Serialize)]
struct Participant<'a> {
    participant: &'a str,
    index: u32,
    block_order: String,
    created_us: i64,
    consented_us: Option<i64>,
    finished_us: Option<i64>,
    withdrawn_us: Option<i64>,
    recruitment_id_sha256: Option<&'a str>,
}

#[derive(Serialize)]
struct Event<'a> {
    participant: &'a str,
    time_us: i64,
    event: &'a str,
    block: Option<i32>,
    block_name: String,
    episode: Option<u32>,
    trial_id: Option<&'a str>,
}

#[derive(Serialize)]
struct Answer<'a> {
    participant: &'a str,
    block: i32,
    block_name: String,
    item: &'a str,
    value: Option<u32>,
    text: Option<&'a str>,
    attention_passed: Option<bool>,
    answered_us: i64,
}

#[derive(Serialize)]
struct Trial<'a> {
    trial_id: &'a str,
    participant: &'a str,
    block: i32,
    block_name: String,
    mode: String,
    episode: u32,
    started_us: Option<i64>,
    ended_us: Option<i64>,
    outcome: Option<String>,
    steps: Option<u32>,
    score: Option<i64>,
    shared_return: Option<f64>,
    follow_rate: Option<f64>,
    success: Option<bool>,
    agent_version: Option<String>,
    seed: Option<u64>,
    c1: Option<f64>,
    c2: Option<f64>,
    override_probability: Option<f64>,
    tick_ms: Option<u64>,
    human_timeout_ms: Option<u64>,
    time_scale: Option<f64>,
}

#[derive(Serialize)]
struct Step<'a> {
    trial_id: &'a str,
    participant: &'a str,
    block: i32,
    episode: u32,
    step: u32,
    human_action: i8,
    agent_action: Option<i8>,
    executed_action: i8,
    overridden: bool,
    r1: i32,
    r2: f64,
    reward: f64,
    event: String,
    terminated: bool,
    truncated: bool,
    degraded: bool,
    time_us: i64,
    state_json: String,
    trees_json: String,
    after_json: String,
    z1_json: String,
}

fn json<T: Serialize>(value: &T) -> String {
    serde_json::to_string(value).unwrap_or_default()
}

/// `rows` as CSV (with the header when `header`) or JSON Lines.
fn encode<T: Serialize>(
    rows: &[T],
    format: v1::ExportFormat,
    header: bool,
) -> Result<Vec<u8>, Status> {
    let failed = |e: &dyn std::fmt::Display| Status::internal(format!("encoding the export: {e}"));
    if format == v1::ExportFormat::Jsonl {
        let mut out = Vec::new();
        for row in rows {
            serde_json::to_writer(&mut out, row).map_err(|e| failed(&e))?;
            out.push(b'\n');
        }
        return Ok(out);
    }
    let mut w = csv::WriterBuilder::new()
        .has_headers(header)
        .from_writer(Vec::new());
    for row in rows {
        w.serialize(row).map_err(|e| failed(&e))?;
    }
    w.into_inner().map_err(|e| failed(&e))
}

/// Sends `data` as chunks of `file` (one empty chunk for an empty file).
async fn send(tx: &Sender, file: &str, data: &[u8]) -> Result<(), Status> {
    let empty: &[&[u8]] = &[&[]];
    let pieces: Vec<&[u8]> = if data.is_empty() {
        empty.to_vec()
    } else {
        data.chunks(CHUNK).collect()
    };
    for piece in pieces {
        let chunk = v1::ExportChunk {
            file: file.to_owned(),
            data: piece.to_vec(),
        };
        tx.send(Ok(chunk))
            .await
            .map_err(|_| Status::cancelled("the export's reader went away"))?;
    }
    Ok(())
}

/// Sends every file of `study`'s export to `tx`.
///
/// # Errors
/// The datastore's error, or CANCELLED when the reader went away.
pub async fn run(
    store: &StudyStore,
    datastore: &Datastore,
    study: &StudyRow,
    format: v1::ExportFormat,
    tx: &Sender,
) -> Result<(), Status> {
    let def = &study.definition;
    let name = &def.name;
    let ext = if format == v1::ExportFormat::Jsonl {
        "jsonl"
    } else {
        "csv"
    };
    let block = |b: i32| {
        if b == PRACTICE {
            def.practice.as_ref()
        } else {
            usize::try_from(b).ok().and_then(|b| def.blocks.get(b))
        }
    };
    let block_name = |b: i32| match block(b) {
        Some(block) => block.name.clone(),
        None if b == FINAL => "final".to_owned(),
        None => String::new(),
    };
    send(tx, "README.md", README.replace("{ext}", ext).as_bytes()).await?;
    let definition = serde_json::to_vec_pretty(&StudyJson::from(def)).unwrap_or_default();
    send(tx, "study.json", &definition).await?;

    let participants = store.participants(name).await?;
    let rows: Vec<Participant> = participants
        .iter()
        .map(|p| Participant {
            participant: &p.code,
            index: p.index,
            block_order: p
                .order
                .iter()
                .map(|b| block_name(*b as i32))
                .collect::<Vec<_>>()
                .join(" "),
            created_us: p.created_us,
            consented_us: p.consented_us,
            finished_us: p.finished_us,
            withdrawn_us: p.withdrawn_us,
            recruitment_id_sha256: p.recruitment_hash.as_deref(),
        })
        .collect();
    send(
        tx,
        &format!("participants.{ext}"),
        &encode(&rows, format, true)?,
    )
    .await?;

    let events = store.events(name).await?;
    let rows: Vec<Event> = events
        .iter()
        .map(|e| Event {
            participant: &e.code,
            time_us: e.time_us,
            event: &e.event,
            block: e.block,
            block_name: e.block.map(block_name).unwrap_or_default(),
            episode: e.episode,
            trial_id: e.trial_id.as_deref(),
        })
        .collect();
    send(tx, &format!("events.{ext}"), &encode(&rows, format, true)?).await?;

    let answers = store.answers(None, Some(name)).await?;
    let rows: Vec<Answer> = answers
        .iter()
        .map(|a| {
            let item = questionnaire_of(def, a.block)
                .iter()
                .find(|i| i.id == a.item);
            let (value, text) = match &a.answer {
                AnswerValue::Scale(n) => (Some(*n), None),
                AnswerValue::Text(t) => (None, Some(t.as_str())),
            };
            Answer {
                participant: &a.code,
                block: a.block,
                block_name: block_name(a.block),
                item: &a.item,
                value,
                text,
                attention_passed: item.and_then(|i| attention(i, &a.answer)),
                answered_us: a.answered_us,
            }
        })
        .collect();
    send(tx, &format!("answers.{ext}"), &encode(&rows, format, true)?).await?;

    let played = store.episode_trials(None, Some(name)).await?;
    let records = store.trial_records(name).await?;
    let rows: Vec<Trial> = played
        .iter()
        .map(|t| {
            let row = records.get(&t.trial_id);
            let metrics = row.and_then(|r| r.metrics);
            // The conditions the trial ran under, as its record holds them.
            let config = row.and_then(|r| serde_json::from_str::<TrialConfig>(&r.spec_json).ok());
            let mode = block(t.block).map(|b| b.mode);
            // In a manual block no agent acts: its surrogate's suggestion is
            // recorded, but nobody follows it.
            let with_agent = mode != Some(v1::StudyMode::Manual as i32);
            Trial {
                trial_id: &t.trial_id,
                participant: &t.code,
                block: t.block,
                block_name: block_name(t.block),
                mode: mode
                    .map(tandem_proto::names::name_of::<v1::StudyMode>)
                    .unwrap_or_default(),
                episode: t.episode,
                started_us: row.map(|r| r.started_us),
                ended_us: row.and_then(|r| r.ended_us),
                outcome: row.and_then(|r| r.outcome).map(tandem_proto::names::name),
                steps: metrics.map(|m| m.steps),
                score: metrics.map(|m| m.score),
                shared_return: metrics.map(|m| m.return_),
                follow_rate: metrics
                    .filter(|m| with_agent && m.ha_interactions > 0)
                    .map(|m| f64::from(m.aa_followed) / f64::from(m.ha_interactions)),
                success: metrics.map(|m| m.success),
                agent_version: row.map(|r| r.agent_version.clone()),
                seed: config.as_ref().map(|c| c.seed),
                c1: config.as_ref().filter(|_| with_agent).map(|c| c.assist.c1),
                c2: config.as_ref().filter(|_| with_agent).map(|c| c.assist.c2),
                override_probability: config
                    .as_ref()
                    .filter(|_| with_agent)
                    .and_then(|c| c.assist.override_p),
                tick_ms: config.as_ref().map(|c| {
                    c.labels
                        .get(TICK_LABEL)
                        .and_then(|t| t.parse().ok())
                        .unwrap_or(0)
                }),
                human_timeout_ms: config.as_ref().map(|c| c.human_timeout_ms),
                time_scale: config.as_ref().map(|c| c.time_scale),
            }
        })
        .collect();
    send(tx, &format!("trials.{ext}"), &encode(&rows, format, true)?).await?;

    let file = format!("steps.{ext}");
    let mut header = true;
    for t in &played {
        let steps = datastore.steps(&t.trial_id, 0).await?;
        let rows: Vec<Step> = steps
            .iter()
            .map(|s| Step {
                trial_id: &t.trial_id,
                participant: &t.code,
                block: t.block,
                episode: t.episode,
                step: s.step,
                human_action: s.human_action,
                agent_action: s.agent_action,
                executed_action: s.executed_action,
                overridden: s.overridden,
                r1: s.r1,
                r2: s.r2,
                reward: s.reward,
                event: tandem_proto::names::name(s.event),
                terminated: s.terminated,
                truncated: s.truncated,
                degraded: s.degraded,
                time_us: s.time_us,
                state_json: json(&s.state),
                trees_json: json(&s.trees),
                after_json: s.after.as_ref().map(json).unwrap_or_default(),
                z1_json: json(&s.z1),
            })
            .collect();
        if rows.is_empty() {
            continue;
        }
        send(tx, &file, &encode(&rows, format, header)?).await?;
        header = false;
    }
    if header {
        // No step yet: the file still comes, empty.
        send(tx, &file, &[]).await?;
    }
    Ok(())
}
