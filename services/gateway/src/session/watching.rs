//! A watch session: a trial's steps from WatchTrial, forwarded to the page.

use tandem_proto::v1;
use tokio_util::sync::CancellationToken;

use crate::Gateway;
use crate::protocol::{ClientMessage, ErrorCode, ProtocolError, Role, ServerMessage};
use crate::view::{StepView, TrialView};

use super::orchestrator::{from_status, load};
use super::socket::{Exit, Received, Socket, receive, send};

pub(super) async fn watch_trial(
    gw: &Gateway,
    socket: &mut impl Socket,
    trial_id: &str,
    stop: &CancellationToken,
) -> Result<Exit, ProtocolError> {
    let mut orchestrator = gw.orchestrator();
    let (trial, mut board) = load(&mut orchestrator, trial_id).await?;
    let mut events = orchestrator
        .watch_trial(v1::WatchTrialRequest {
            id: trial_id.to_owned(),
        })
        .await
        .map_err(|s| from_status(&s))?
        .into_inner();
    let welcome = ServerMessage::Welcome {
        role: Role::Watcher,
        trial: Box::new(TrialView::new(&trial)),
        frame: board.frame(),
        timing: None,
        crane: board.crane(),
    };
    if !send(socket, &welcome).await {
        return Ok(Exit::Closed);
    }
    loop {
        let reply = tokio::select! {
            () = stop.cancelled() => return Ok(Exit::Closed),
            event = events.message() => match event {
                Ok(Some(v1::TrialEvent { kind: Some(v1::trial_event::Kind::Step(s)) })) => {
                    ServerMessage::Step(Box::new(StepView::new(&s, &mut board)))
                }
                Ok(Some(v1::TrialEvent { kind: Some(v1::trial_event::Kind::Ended(t)) })) => {
                    send(socket, &ServerMessage::Ended { trial: Box::new(TrialView::new(&t)) }).await;
                    return Ok(Exit::Done);
                }
                Ok(Some(_)) => continue,
                Ok(None) | Err(_) => {
                    let gone = ProtocolError::new(ErrorCode::Unavailable, "the trial's stream ended");
                    send(socket, &gone.into()).await;
                    return Ok(Exit::Done);
                }
            },
            received = receive(socket) => match received {
                Received::Gone => return Ok(Exit::Closed),
                Received::Nothing => continue,
                Received::Refused(e) => e.into(),
                Received::Message(ClientMessage::Ping) => ServerMessage::Pong,
                Received::Message(_) => {
                    ProtocolError::new(ErrorCode::OutOfOrder, "a watcher only watches (and pings)").into()
                }
            },
        };
        if !send(socket, &reply).await {
            return Ok(Exit::Closed);
        }
    }
}
