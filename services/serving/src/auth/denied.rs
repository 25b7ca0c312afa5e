//! Why a call is refused at the door: no token, a token this server does
//! not know, a role below the method's, or another operator's trial.

use super::role::Role;

/// Why a caller may not make a call.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Denied {
    /// The server needs a token and the call carries none.
    #[error("this server needs a token: authorization: Bearer TOKEN")]
    NoToken,
    /// The token is not in the server's token file.
    #[error("the token is not one this server knows")]
    UnknownToken,
    /// The caller's role is below the one the method needs.
    #[error("{path} needs the {needed} role; {name:?} is {role}")]
    Role {
        /// The method.
        path: String,
        /// The role it needs.
        needed: Role,
        /// The caller's name.
        name: String,
        /// The caller's role.
        role: Role,
    },
    /// An operator asked to act in a trial whose client human is another.
    #[error("operator {0:?} may join only its own trials")]
    OthersTrial(String),
}

impl Denied {
    /// Whether the caller is unknown (rather than known and not allowed).
    pub fn unauthenticated(&self) -> bool {
        matches!(self, Self::NoToken | Self::UnknownToken)
    }
}
