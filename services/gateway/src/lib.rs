//! The human-actor gateway (DESIGN §6): the operator web UI and the bridge
//! between browsers and the orchestrator.
//!
//! - `GET /` serves the page (`web/`, embedded at build time, so `tandem up`
//!   needs no files at run time).
//! - `/api/v1/…` is a small JSON API for the lobby and the research page:
//!   list, start, claim and stop trials; list, start and follow training
//!   jobs (server-sent events from the trainer's `WatchJob`); list the
//!   registry's models, live and candidates, with their jobs' gates; log in
//!   and out ([`login`]: with a token file, operators reach only their own
//!   trials).
//! - `/api/v1/ws` is the WebSocket of a play or watch session
//!   ([`protocol`], documented in `web/PROTOCOL.md`): an operator's session
//!   is one `JoinTrial` stream to the orchestrator, a watcher's one
//!   `WatchTrial` stream.
//!
//! The gateway holds no trial state beyond which operator may act in which
//! trial ([`claims`]); the orchestrator keeps the human slot and its timeout,
//! so a page that reloads within the human timeout rejoins the same step.

pub mod api;
mod assets;
pub mod claims;
pub mod crane;
mod error;
#[cfg(test)]
mod fake;
mod gateway;
pub mod guard;
mod https;
pub mod jobs;
pub mod login;
mod logins;
pub mod models;
pub mod protocol;
mod routes;
mod serve;
mod session;
pub mod study;
pub mod throttle;
pub mod view;

pub use gateway::{ABANDON_AFTER, Gateway, GatewayOptions, MAX_SESSIONS};
pub use serve::serve;
