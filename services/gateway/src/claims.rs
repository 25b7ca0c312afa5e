//! Which operator may act in which trial.
//!
//! The orchestrator lets one client hold a trial's human slot at a time;
//! the gateway adds *who*: the lobby hands the operator who starts (or
//! claims) a trial a random token, and only that token joins its human slot.
//! The page keeps the token so a reload rejoins; another operator's page
//! cannot act in the trial, though anyone may watch it.

use std::collections::HashMap;
use std::sync::Mutex;

use rand::RngExt;

use crate::protocol::Timing;

/// An operator's hold on a trial.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Claim {
    /// The operator's name (labels the recordings).
    pub operator: String,
    /// How the page takes the operator's actions.
    pub timing: Timing,
    token: String,
}

/// Why a claim is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ClaimError {
    /// Another operator holds the trial.
    #[error("trial {0} belongs to another operator")]
    Taken(String),
    /// The token is not the trial's.
    #[error("this page's token does not open trial {0}")]
    NotYours(String),
}

/// The claims of one gateway.
#[derive(Debug, Default)]
pub struct Claims {
    by_trial: Mutex<HashMap<String, Claim>>,
}

impl Claims {
    /// Gives `trial` to `operator` and returns the token for it.
    ///
    /// # Errors
    /// [`ClaimError::Taken`] when someone holds it.
    pub fn grant(&self, trial: &str, operator: &str, timing: Timing) -> Result<String, ClaimError> {
        let mut claims = self.by_trial.lock().unwrap_or_else(|e| e.into_inner());
        if claims.contains_key(trial) {
            return Err(ClaimError::Taken(trial.to_owned()));
        }
        let token = format!("{:032x}", rand::rng().random::<u128>());
        claims.insert(
            trial.to_owned(),
            Claim {
                operator: operator.to_owned(),
                timing,
                token: token.clone(),
            },
        );
        Ok(token)
    }

    /// The token of `operator`'s claim on `trial`, made now if nobody
    /// holds it (a participant's page that comes back gets its token again:
    /// the participant's code is their credential).
    ///
    /// # Errors
    /// [`ClaimError::Taken`] when another operator holds it.
    pub fn grant_or_renew(
        &self,
        trial: &str,
        operator: &str,
        timing: Timing,
    ) -> Result<String, ClaimError> {
        {
            let claims = self.by_trial.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(claim) = claims.get(trial) {
                if claim.operator != operator {
                    return Err(ClaimError::Taken(trial.to_owned()));
                }
                return Ok(claim.token.clone());
            }
        }
        self.grant(trial, operator, timing)
    }

    /// The claim that `token` opens.
    ///
    /// # Errors
    /// [`ClaimError::NotYours`] for any other token, or an unclaimed trial.
    pub fn check(&self, trial: &str, token: &str) -> Result<Claim, ClaimError> {
        let claims = self.by_trial.lock().unwrap_or_else(|e| e.into_inner());
        match claims.get(trial) {
            Some(c) if c.token == token => Ok(c.clone()),
            _ => Err(ClaimError::NotYours(trial.to_owned())),
        }
    }

    /// The operator who holds `trial`, if one does.
    pub fn operator_of(&self, trial: &str) -> Option<String> {
        let claims = self.by_trial.lock().unwrap_or_else(|e| e.into_inner());
        claims.get(trial).map(|c| c.operator.clone())
    }

    /// Whether someone holds `trial`.
    pub fn is_claimed(&self, trial: &str) -> bool {
        self.by_trial
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .contains_key(trial)
    }

    /// Forgets an ended trial's claim.
    pub fn forget(&self, trial: &str) {
        self.by_trial
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(trial);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_granted_token_opens_a_trial() {
        let claims = Claims::default();
        let token = claims.grant("t1", "ada", Timing::Lockstep).unwrap();
        assert_eq!(token.len(), 32);
        assert_eq!(claims.check("t1", &token).unwrap().operator, "ada");
        assert_eq!(
            claims.check("t1", "guess"),
            Err(ClaimError::NotYours("t1".into()))
        );
        assert!(claims.check("t2", &token).is_err());
        assert_eq!(
            claims.grant("t1", "bob", Timing::Lockstep),
            Err(ClaimError::Taken("t1".into()))
        );
        let other = claims.grant("t2", "bob", Timing::Lockstep).unwrap();
        assert_ne!(token, other);
        claims.forget("t1");
        assert!(!claims.is_claimed("t1"));
    }
}
