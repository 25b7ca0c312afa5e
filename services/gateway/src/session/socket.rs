//! The page's side of a session: the WebSocket (or a stand-in for it),
//! one received message at a time within the page's budget, and sending.

use axum::extract::ws::Message;
use futures_util::{Sink, SinkExt, Stream, StreamExt};

use crate::protocol::{ClientMessage, ErrorCode, ProtocolError, ServerMessage, parse};

use super::metered::{MESSAGE_BURST, MESSAGES_PER_SECOND, Metered};

/// What a session talks over: axum's WebSocket, or anything with its two
/// halves (the unit tests use a pair of channels), with its page's budget
/// of messages ([`Metered`]).
pub trait Socket:
    Stream<Item = Result<Message, axum::Error>> + Sink<Message> + Unpin + Send
{
    /// Spends one message of the page's budget; false when it is spent.
    fn admit(&mut self) -> bool;
}

impl<T> Socket for Metered<T>
where
    T: Stream<Item = Result<Message, axum::Error>> + Sink<Message> + Unpin + Send,
{
    fn admit(&mut self) -> bool {
        Metered::admit(self)
    }
}

/// Why a session loop returned.
pub(super) enum Exit {
    /// The browser went away (or the gateway stops): close.
    Closed,
    /// The trial ended (or its stream did): close after the last message.
    Done,
}

/// What one received WebSocket message is.
pub(super) enum Received {
    Message(ClientMessage),
    Refused(ProtocolError),
    Gone,
    Nothing,
}

pub(super) async fn receive(socket: &mut impl Socket) -> Received {
    match socket.next().await {
        None | Some(Err(_)) | Some(Ok(Message::Close(_))) => Received::Gone,
        Some(Ok(Message::Text(_) | Message::Binary(_))) if !socket.admit() => {
            Received::Refused(ProtocolError::new(
                ErrorCode::RateLimited,
                format!(
                    "more than {MESSAGES_PER_SECOND} messages a second (bursts of {MESSAGE_BURST}); this one was dropped"
                ),
            ))
        }
        Some(Ok(Message::Text(text))) => match parse(text.as_str()) {
            Ok(m) => Received::Message(m),
            Err(e) => Received::Refused(e),
        },
        Some(Ok(Message::Binary(_))) => Received::Refused(ProtocolError::new(
            ErrorCode::BadMessage,
            "messages are JSON text frames",
        )),
        Some(Ok(Message::Ping(_) | Message::Pong(_))) => Received::Nothing,
    }
}

/// Sends one message; false when the browser is gone.
pub(super) async fn send(socket: &mut impl Socket, message: &ServerMessage) -> bool {
    socket
        .send(Message::Text(message.to_text().into()))
        .await
        .is_ok()
}
