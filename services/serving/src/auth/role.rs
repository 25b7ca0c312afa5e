//! The roles a token gives.

use serde::{Deserialize, Serialize};

use super::error::AuthError;

/// What a caller may do; each role may do what the ones before it may.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Joins its own trials as their client actor.
    Operator,
    /// Runs trials and jobs, reads and exports data and models.
    Researcher,
    /// Deletes data and publishes models.
    Admin,
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Role::Operator => "operator",
            Role::Researcher => "researcher",
            Role::Admin => "admin",
        })
    }
}

impl std::str::FromStr for Role {
    type Err = AuthError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "operator" => Ok(Role::Operator),
            "researcher" => Ok(Role::Researcher),
            "admin" => Ok(Role::Admin),
            other => Err(AuthError::Role(other.to_owned())),
        }
    }
}
