//! The streams the service keeps going after it answers: a watcher's
//! events of a running or recorded trial, and a joined client's frames
//! passed on to its trial.

use std::sync::Arc;

use tandem_datastore::{Datastore, DatastoreError, StepRow, step_to_wire};
use tandem_proto::v1::{
    self, JoinTrialRequest, JoinTrialResponse, Trial, TrialEvent, join_trial_request, trial_event,
};
use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tonic::{Status, Streaming};

use crate::trial::{ClientEvent, TrialHandle};

fn step_event(step: v1::Step) -> Result<TrialEvent, Status> {
    Ok(TrialEvent {
        kind: Some(trial_event::Kind::Step(step)),
    })
}

/// Sends a watcher of running trial `handle` each step, how many are
/// durable, and the end, as they come; once the trial's steps leave memory
/// (it ended), the rest from `store`.
pub(super) async fn watch_live(
    handle: Arc<TrialHandle>,
    store: Option<Datastore>,
    tx: mpsc::Sender<Result<TrialEvent, Status>>,
) {
    let mut changed = handle.subscribe();
    let mut durable = handle.durable();
    let (mut next, mut told) = (0, 0);
    loop {
        changed.borrow_and_update();
        let Some((steps, ended)) = handle.steps_since(next) else {
            // The steps left memory for the datastore (the
            // trial ended): the rest from there.
            if let Some(store) = store {
                let rest = store.steps(&handle.id, next as u32).await;
                send_stored(&tx, next as u32, rest, handle.to_proto()).await;
            }
            return;
        };
        next += steps.len();
        for step in steps {
            if tx.send(step_event(step)).await.is_err() {
                return;
            }
        }
        // Never more than the watcher has been sent.
        let committed = durable
            .as_mut()
            .map_or(0, |d| (*d.borrow_and_update()).min(next as u32));
        if committed > told {
            told = committed;
            let event = TrialEvent {
                kind: Some(trial_event::Kind::Durable(v1::DurableSteps {
                    steps: committed,
                })),
            };
            if tx.send(Ok(event)).await.is_err() {
                return;
            }
        }
        if ended {
            let end = TrialEvent {
                kind: Some(trial_event::Kind::Ended(handle.to_proto())),
            };
            let _ = tx.send(Ok(end)).await;
            return;
        }
        let more = async {
            match durable.as_mut() {
                Some(d) => d.changed().await.is_ok(),
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            step = changed.changed() => if step.is_err() {
                return;
            },
            // The count stays readable once the writer
            // stops tracking the trial (at its end).
            tracked = more => if !tracked {
                durable = None;
            },
        }
    }
}

/// Sends a watcher the datastore's `steps` of an ended trial (those from
/// step `from` on), that all of them are durable, then `end` (or the read's
/// error).
pub(super) async fn send_stored(
    tx: &mpsc::Sender<Result<TrialEvent, Status>>,
    from: u32,
    steps: Result<Vec<StepRow>, DatastoreError>,
    end: Trial,
) {
    let steps = match steps {
        Ok(steps) => steps,
        Err(e) => {
            let _ = tx.send(Err(e.into())).await;
            return;
        }
    };
    for step in &steps {
        if tx.send(step_event(step_to_wire(step))).await.is_err() {
            return;
        }
    }
    let stored = from + steps.len() as u32;
    if stored > 0 {
        let durable = TrialEvent {
            kind: Some(trial_event::Kind::Durable(v1::DurableSteps {
                steps: stored,
            })),
        };
        if tx.send(Ok(durable)).await.is_err() {
            return;
        }
    }
    let end = TrialEvent {
        kind: Some(trial_event::Kind::Ended(end)),
    };
    let _ = tx.send(Ok(end)).await;
}

/// Passes a joined client's frames on to its trial (`session` of `handle`)
/// until its stream ends, then frees the human slot. A frame that is
/// neither an action nor an assist change gets an error frame on `errors`,
/// and the stream stays open.
pub(super) async fn relay(
    mut incoming: Streaming<JoinTrialRequest>,
    events: mpsc::Sender<ClientEvent>,
    errors: mpsc::Sender<Result<JoinTrialResponse, Status>>,
    handle: Arc<TrialHandle>,
    session: u64,
) {
    while let Some(frame) = incoming.next().await {
        let event = match frame {
            Ok(JoinTrialRequest {
                kind: Some(join_trial_request::Kind::Action(frame)),
            }) => ClientEvent::Action { session, frame },
            Ok(JoinTrialRequest {
                kind: Some(join_trial_request::Kind::Assist(settings)),
            }) => ClientEvent::Assist { session, settings },
            // A second join or an empty frame: an error frame, and
            // the stream stays open.
            Ok(_) => {
                let error = v1::ErrorFrame {
                    code: tonic::Code::InvalidArgument as i32,
                    message: "after `join`, only `action` and `assist` frames are accepted"
                        .to_owned(),
                };
                let frame = JoinTrialResponse {
                    kind: Some(v1::join_trial_response::Kind::Error(error)),
                };
                let _ = errors.try_send(Ok(frame));
                continue;
            }
            Err(_) => break,
        };
        if events.send(event).await.is_err() {
            break;
        }
    }
    handle.release(session);
    let _ = events.send(ClientEvent::Left { session }).await;
    tracing::info!(trial = %handle.id, session, "client left");
}
