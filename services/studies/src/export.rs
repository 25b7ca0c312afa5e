//! A study's data as files: one per table (CSV or JSON Lines), the
//! definition, and a README of the columns. The recruitment ids' hashes
//! are exported; the salt and the ids never are.

use serde::Serialize;
use tandem_datastore::study::{Answer as AnswerValue, EpisodeTrial, StudyRow, StudyStore};
use tandem_datastore::{Datastore, StepRow, TrialRow};
use tandem_orchestrator::TrialConfig;
use tandem_proto::v1;
use tandem_wire::study::{Part, StudyJson, questionnaire_of};
use tandem_wire::trial::TICK_LABEL;
use tokio::sync::mpsc;

use super::answers::attention;
use crate::error::ExportError;

/// Bytes per chunk on the wire.
const CHUNK: usize = 64 * 1024;

/// What the export's README says of each file and column.
const README: &str = include_str!("export_readme.md");

/// Where the export's chunks go, and its error if it stops early.
pub type Sender = mpsc::Sender<Result<v1::ExportChunk, ExportError>>;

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
) -> Result<Vec<u8>, ExportError> {
    let failed = |e: &dyn std::fmt::Display| ExportError::Encode(e.to_string());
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

/// One export on its way: the study, the format and where the chunks go.
struct Export<'a> {
    store: &'a StudyStore,
    datastore: &'a Datastore,
    def: &'a v1::StudyDefinition,
    format: v1::ExportFormat,
    tx: &'a Sender,
}

impl Export<'_> {
    /// The files' extension.
    fn ext(&self) -> &'static str {
        if self.format == v1::ExportFormat::Jsonl {
            "jsonl"
        } else {
            "csv"
        }
    }

    /// The block of part `p` of the definition (none for the final
    /// questionnaire).
    fn block(&self, p: Part) -> Option<&v1::StudyBlock> {
        match p {
            Part::Practice => self.def.practice.as_ref(),
            Part::Block(b) => self.def.blocks.get(b as usize),
            Part::Final => None,
        }
    }

    /// Part `p`'s name: its block's, or "final" for the final
    /// questionnaire.
    fn block_name(&self, p: Part) -> String {
        match (self.block(p), p) {
            (Some(block), _) => block.name.clone(),
            (None, Part::Final) => "final".to_owned(),
            (None, _) => String::new(),
        }
    }

    /// Sends `data` as chunks of `file` (one empty chunk for an empty file).
    async fn send(&self, file: &str, data: &[u8]) -> Result<(), ExportError> {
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
            self.tx
                .send(Ok(chunk))
                .await
                .map_err(|_| ExportError::ReaderGone)?;
        }
        Ok(())
    }

    /// Sends `rows` as the table `table`, with its header.
    async fn table<T: Serialize>(&self, table: &str, rows: &[T]) -> Result<(), ExportError> {
        let file = format!("{table}.{}", self.ext());
        self.send(&file, &encode(rows, self.format, true)?).await
    }

    /// The README and the definition.
    async fn about(&self) -> Result<(), ExportError> {
        self.send("README.md", README.replace("{ext}", self.ext()).as_bytes())
            .await?;
        let definition = serde_json::to_vec_pretty(&StudyJson::from(self.def)).unwrap_or_default();
        self.send("study.json", &definition).await
    }

    async fn participants(&self) -> Result<(), ExportError> {
        let participants = self.store.participants(&self.def.name).await?;
        let rows: Vec<Participant> = participants
            .iter()
            .map(|p| Participant {
                participant: &p.code,
                index: p.index,
                block_order: p
                    .order
                    .iter()
                    .map(|&b| self.block_name(Part::Block(b)))
                    .collect::<Vec<_>>()
                    .join(" "),
                created_us: p.created_us,
                consented_us: p.consented_us,
                finished_us: p.finished_us,
                withdrawn_us: p.withdrawn_us,
                recruitment_id_sha256: p.recruitment_hash.as_deref(),
            })
            .collect();
        self.table("participants", &rows).await
    }

    async fn events(&self) -> Result<(), ExportError> {
        let events = self.store.events(&self.def.name).await?;
        let rows: Vec<Event> = events
            .iter()
            .map(|e| Event {
                participant: &e.code,
                time_us: e.time_us,
                event: &e.event,
                block: e.block.map(Part::number),
                block_name: e.block.map(|b| self.block_name(b)).unwrap_or_default(),
                episode: e.episode,
                trial_id: e.trial_id.as_deref(),
            })
            .collect();
        self.table("events", &rows).await
    }

    async fn answers(&self) -> Result<(), ExportError> {
        let answers = self.store.answers(None, Some(&self.def.name)).await?;
        let rows: Vec<Answer> = answers
            .iter()
            .map(|a| {
                let item = questionnaire_of(self.def, a.block)
                    .iter()
                    .find(|i| i.id == a.item);
                let (value, text) = match &a.answer {
                    AnswerValue::Scale(n) => (Some(*n), None),
                    AnswerValue::Text(t) => (None, Some(t.as_str())),
                };
                Answer {
                    participant: &a.code,
                    block: a.block.number(),
                    block_name: self.block_name(a.block),
                    item: &a.item,
                    value,
                    text,
                    attention_passed: item.and_then(|i| attention(i, &a.answer)),
                    answered_us: a.answered_us,
                }
            })
            .collect();
        self.table("answers", &rows).await
    }

    async fn trials(&self, played: &[EpisodeTrial]) -> Result<(), ExportError> {
        let records = self.store.trial_records(&self.def.name).await?;
        let rows: Vec<Trial> = played
            .iter()
            .map(|t| self.trial(t, records.get(&t.trial_id)))
            .collect();
        self.table("trials", &rows).await
    }

    /// The row of episode trial `t`, with what its record `row` holds.
    fn trial<'t>(&self, t: &'t EpisodeTrial, row: Option<&TrialRow>) -> Trial<'t> {
        let metrics = row.and_then(|r| r.metrics);
        // The conditions the trial ran under, as its record holds them.
        let config = row.and_then(|r| serde_json::from_str::<TrialConfig>(&r.spec_json).ok());
        let mode = self.block(t.block).map(|b| b.mode);
        // In a manual block no agent acts: its surrogate's suggestion is
        // recorded, but nobody follows it.
        let with_agent = mode != Some(v1::StudyMode::Manual as i32);
        let assist = config.as_ref().filter(|_| with_agent).map(|c| &c.assist);
        Trial {
            trial_id: &t.trial_id,
            participant: &t.code,
            block: t.block.number(),
            block_name: self.block_name(t.block),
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
            c1: assist.map(|a| a.c1),
            c2: assist.map(|a| a.c2),
            override_probability: assist.and_then(|a| a.override_p),
            tick_ms: config.as_ref().map(|c| {
                c.labels
                    .get(TICK_LABEL)
                    .and_then(|t| t.parse().ok())
                    .unwrap_or(0)
            }),
            human_timeout_ms: config.as_ref().map(|c| c.human_timeout_ms),
            time_scale: config.as_ref().map(|c| c.time_scale),
        }
    }

    /// The steps of every played trial, one file, trial after trial.
    async fn steps(&self, played: &[EpisodeTrial]) -> Result<(), ExportError> {
        let file = format!("steps.{}", self.ext());
        let mut header = true;
        for t in played {
            let steps = self.datastore.steps(&t.trial_id, 0).await?;
            let rows: Vec<Step> = steps.iter().map(|s| step(t, s)).collect();
            if rows.is_empty() {
                continue;
            }
            self.send(&file, &encode(&rows, self.format, header)?)
                .await?;
            header = false;
        }
        if header {
            // No step yet: the file still comes, empty.
            self.send(&file, &[]).await?;
        }
        Ok(())
    }
}

/// The row of step `s` of episode trial `t`.
fn step<'t>(t: &'t EpisodeTrial, s: &StepRow) -> Step<'t> {
    Step {
        trial_id: &t.trial_id,
        participant: &t.code,
        block: t.block.number(),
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
    }
}

/// Sends every file of `study`'s export to `tx`.
///
/// # Errors
/// The datastore's error, or [`ExportError::ReaderGone`] when the reader
/// went away.
pub async fn run(
    store: &StudyStore,
    datastore: &Datastore,
    study: &StudyRow,
    format: v1::ExportFormat,
    tx: &Sender,
) -> Result<(), ExportError> {
    let export = Export {
        store,
        datastore,
        def: &study.definition,
        format,
        tx,
    };
    export.about().await?;
    export.participants().await?;
    export.events().await?;
    export.answers().await?;
    let played = store
        .episode_trials(None, Some(&study.definition.name))
        .await?;
    export.trials(&played).await?;
    export.steps(&played).await
}
