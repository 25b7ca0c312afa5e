//! The clients: client actors that play recorded trials over `JoinTrial`,
//! and researchers who start recorded trials of simulated humans and watch
//! them. Each keeps a log of what it was told — each trial it started, the
//! steps acknowledged durable, the end it saw or how its stream broke, and
//! every refused start — for the checker to hold against the datastore.
//! A client whose orchestrator is down or stalled moves on to the next.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::Serialize;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::{
    self, JoinTrialRequest, WatchTrialRequest, join_trial_request, join_trial_response, trial_event,
};
use tandem_serving::auth::AuthChannel;
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;
use tokio_util::sync::CancellationToken;

use crate::platform::bench::{client, shared, simulated, start};

/// A stream that sends nothing for this long is given up as stalled (the
/// nemesis pauses an orchestrator for a few seconds at most).
const STALLED: Duration = Duration::from_secs(30);

/// What one client was told about one trial it started.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TrialLog {
    /// The trial's id, as StartTrial answered it.
    pub id: String,
    /// Played by a client actor (or simulated and watched).
    pub client_actor: bool,
    /// Steps 0 to `durable` − 1 were acknowledged as committed.
    pub durable: u32,
    /// Steps streamed to the client.
    pub streamed: u32,
    /// The outcome the stream ended with, if it ended.
    pub end: Option<String>,
    /// How the stream broke instead (a gRPC code), if it did.
    pub broke: Option<String>,
}

/// Every client's log.
#[derive(Debug, Default)]
pub struct Log {
    /// The trials started, by id.
    pub trials: BTreeMap<String, TrialLog>,
    /// Starts refused, by gRPC code.
    pub refused_starts: BTreeMap<String, u64>,
    /// Starts answered ALREADY_EXISTS: the client's own trial said to
    /// exist (an anomaly), with the answer.
    pub already_exists: Vec<String>,
}

impl Log {
    /// A start refused with `code` (and `message`, kept for ALREADY_EXISTS).
    fn refused(&mut self, code: tonic::Code, message: &str) {
        if code == tonic::Code::AlreadyExists {
            self.already_exists.push(message.to_owned());
        }
        *self.refused_starts.entry(format!("{code:?}")).or_default() += 1;
    }
}

/// One client: plays (or starts and watches) trials one after another,
/// each on the next orchestrator in `channels`, until `stop`.
pub async fn run(
    channels: Vec<AuthChannel>,
    first: usize,
    client_actor: bool,
    seed: u64,
    log: Arc<Mutex<Log>>,
    stop: CancellationToken,
) {
    for n in 0.. {
        if stop.is_cancelled() {
            return;
        }
        let ch = channels[(first + n) % channels.len()].clone();
        let human = if client_actor {
            client()
        } else {
            simulated("medium")
        };
        let spec = shared(&human, seed + n as u64);
        let mut c = OrchestratorClient::new(ch);
        let trial = match tokio::time::timeout(STALLED, start(&mut c, spec)).await {
            Ok(Ok(trial)) => trial,
            Ok(Err(e)) => {
                // A failure that is no gRPC status (a broken channel) is
                // counted as UNKNOWN.
                let (code, message) = match e.downcast_ref::<tonic::Status>() {
                    Some(status) => (status.code(), status.message().to_owned()),
                    None => (tonic::Code::Unknown, e.to_string()),
                };
                log.lock().expect("log").refused(code, &message);
                // Down or stalled: the next one, after a breath.
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
            Err(_) => {
                log.lock()
                    .expect("log")
                    .refused(tonic::Code::DeadlineExceeded, "stalled");
                continue;
            }
        };
        let mut seen = TrialLog {
            id: trial.id.clone(),
            client_actor,
            ..TrialLog::default()
        };
        log.lock()
            .expect("log")
            .trials
            .insert(trial.id.clone(), seen.clone());
        let broke = if client_actor {
            play(&mut c, &trial.id, &mut seen, &log).await
        } else {
            watch(&mut c, &trial.id, &mut seen, &log).await
        };
        seen.broke = broke;
        log.lock().expect("log").trials.insert(trial.id, seen);
    }
}

/// Records `seen` as it stands (so a run stopped midway keeps it).
fn note(log: &Mutex<Log>, seen: &TrialLog) {
    log.lock()
        .expect("log")
        .trials
        .insert(seen.id.clone(), seen.clone());
}

/// The code of a broken stream, or of a stall.
fn code(status: &tonic::Status) -> Option<String> {
    Some(format!("{:?}", status.code()))
}

/// The next message of `stream`, or how it broke: its gRPC code, a stall
/// past [`STALLED`], or an end before the trial's.
async fn next<T>(stream: &mut tonic::Streaming<T>) -> Result<T, String> {
    match tokio::time::timeout(STALLED, stream.next()).await {
        Err(_) => Err("Stalled".into()),
        Ok(None) => Err("EndedWithoutEnd".into()),
        Ok(Some(Err(status))) => Err(format!("{:?}", status.code())),
        Ok(Some(Ok(message))) => Ok(message),
    }
}

/// Plays the trial as its client actor, cycling through the four moves.
async fn play(
    c: &mut OrchestratorClient<AuthChannel>,
    id: &str,
    seen: &mut TrialLog,
    log: &Mutex<Log>,
) -> Option<String> {
    let (tx, rx) = mpsc::channel(4);
    let join = JoinTrialRequest {
        kind: Some(join_trial_request::Kind::Join(v1::Join {
            trial_id: id.to_owned(),
            name: "faults".into(),
        })),
    };
    tx.send(join).await.ok()?;
    let mut frames = match c.join_trial(ReceiverStream::new(rx)).await {
        Ok(r) => r.into_inner(),
        Err(status) => return code(&status),
    };
    loop {
        let frame = match next(&mut frames).await {
            Ok(frame) => frame,
            Err(broke) => return Some(broke),
        };
        match frame.kind {
            Some(join_trial_response::Kind::Observation(o)) => {
                seen.durable = seen.durable.max(o.durable_steps);
                note(log, seen);
                let action = JoinTrialRequest {
                    kind: Some(join_trial_request::Kind::Action(v1::HumanActionFrame {
                        step: o.step,
                        action: (o.step % 4) as i32 + 1,
                    })),
                };
                if tx.send(action).await.is_err() {
                    return Some("SendFailed".into());
                }
            }
            Some(join_trial_response::Kind::Step(s)) => seen.streamed = s.step + 1,
            Some(join_trial_response::Kind::Ended(t)) => {
                seen.end = Some(format!("{:?}", t.outcome()));
                return None;
            }
            Some(join_trial_response::Kind::Error(e)) => {
                return Some(format!("Error: {}", e.message));
            }
            Some(join_trial_response::Kind::Assist(_)) | None => {}
        }
    }
}

/// Watches the trial of a simulated human to its end.
async fn watch(
    c: &mut OrchestratorClient<AuthChannel>,
    id: &str,
    seen: &mut TrialLog,
    log: &Mutex<Log>,
) -> Option<String> {
    let request = WatchTrialRequest { id: id.to_owned() };
    let mut events = match c.watch_trial(request).await {
        Ok(r) => r.into_inner(),
        Err(status) => return code(&status),
    };
    loop {
        let event = match next(&mut events).await {
            Ok(event) => event,
            Err(broke) => return Some(broke),
        };
        match event.kind {
            Some(trial_event::Kind::Step(s)) => seen.streamed = s.step + 1,
            Some(trial_event::Kind::Durable(d)) => {
                seen.durable = seen.durable.max(d.steps);
                note(log, seen);
            }
            Some(trial_event::Kind::Ended(t)) => {
                seen.end = Some(format!("{:?}", t.outcome()));
                return None;
            }
            None => {}
        }
    }
}
