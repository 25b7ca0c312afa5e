//! A session's socket with a budget of messages: a page may send
//! [`MESSAGES_PER_SECOND`] a second, in bursts of up to [`MESSAGE_BURST`]
//! (a token bucket); a message beyond it is answered `rate_limited` and goes
//! no further, so a flooding page costs the gateway a parse, never an
//! orchestrator call.

use std::pin::Pin;
use std::task::{Context, Poll};
use std::time::Instant;

use axum::extract::ws::Message;
use futures_util::{Sink, Stream};

/// Messages a page may send each second, sustained: an operator presses a
/// few keys a second (two messages each in real time, down and up), a
/// scripted client stepping as fast as the trial answers about a hundred.
pub const MESSAGES_PER_SECOND: f64 = 200.0;

/// Messages a page may send at once.
pub const MESSAGE_BURST: f64 = 400.0;

/// A socket and its page's budget.
pub struct Metered<T> {
    inner: T,
    tokens: f64,
    refilled: Instant,
}

impl<T> Metered<T> {
    /// `inner`, with a full budget.
    pub fn new(inner: T) -> Self {
        Self {
            inner,
            tokens: MESSAGE_BURST,
            refilled: Instant::now(),
        }
    }

    /// Spends one message of the budget; false when it is spent.
    pub fn admit(&mut self) -> bool {
        let now = Instant::now();
        let earned = now.duration_since(self.refilled).as_secs_f64() * MESSAGES_PER_SECOND;
        self.tokens = (self.tokens + earned).min(MESSAGE_BURST);
        self.refilled = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

impl<T: Stream + Unpin> Stream for Metered<T> {
    type Item = T::Item;

    fn poll_next(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        Pin::new(&mut self.inner).poll_next(cx)
    }
}

impl<T: Sink<Message> + Unpin> Sink<Message> for Metered<T> {
    type Error = T::Error;

    fn poll_ready(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        Pin::new(&mut self.inner).poll_ready(cx)
    }

    fn start_send(mut self: Pin<&mut Self>, item: Message) -> Result<(), Self::Error> {
        Pin::new(&mut self.inner).start_send(item)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_close(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        Pin::new(&mut self.inner).poll_close(cx)
    }
}
