//! One trial: its shared state (read by the service, watchers and the client
//! actor) and the task that runs it, step by step.
//!
//! Each step: the human's proposal (a simulated human's, or the client
//! actor's, or none after the human timeout), `z1` from the encoder over the
//! last two steps, `a_A` from the agent, the `assist` step, then the step is
//! kept for watchers, sent to the client and queued for the datastore.
//!
//! A client actor is a person: the trial computes `z1` and `a_A` for all
//! five possible proposals *before* it shows the observation (the policy is
//! greedy, so the answer is the same as asking afterwards), and the step
//! happens the moment the action arrives, with no service hop on the path.

mod client;
mod decide;
mod events;
mod handle;
mod runner;

pub use decide::{AgentSource, Decider, StandIn};
pub use events::ClientEvent;
pub use handle::{JoinRefused, Stop, TrialHandle};
pub use runner::{HumanSource, Runner};
