//! What a trial does while its agent cannot be reached (`TrialSpec.fallback`):
//! it goes on with a stand-in for the agent, each such step marked
//! `degraded`, instead of ending.

use super::error::SpecError;
use serde::{Deserialize, Serialize};
use tandem_proto::v1;

/// The agent's stand-in for a degraded step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fallback {
    /// The human's proposal takes the agent's place; without one the
    /// machine holds its position.
    #[default]
    Human,
    /// The machine holds its position: nothing moves, the step counts.
    Hold,
    /// The exact planner, solved when the trial starts.
    Planner,
}

impl Fallback {
    /// The wire value's fallback (unspecified is [`Fallback::Human`]).
    ///
    /// # Errors
    /// [`SpecError::Fallback`] for a value that names none.
    pub fn from_wire(value: i32) -> Result<Self, SpecError> {
        match v1::Fallback::try_from(value) {
            Ok(v1::Fallback::Unspecified | v1::Fallback::Human) => Ok(Self::Human),
            Ok(v1::Fallback::Hold) => Ok(Self::Hold),
            Ok(v1::Fallback::Planner) => Ok(Self::Planner),
            Err(_) => Err(SpecError::Fallback(value)),
        }
    }

    /// The wire value.
    pub fn to_wire(self) -> v1::Fallback {
        match self {
            Self::Human => v1::Fallback::Human,
            Self::Hold => v1::Fallback::Hold,
            Self::Planner => v1::Fallback::Planner,
        }
    }
}
